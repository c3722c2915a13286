# SPDX-License-Identifier: BSD-3-Clause
"""Keeping DDS on this machine.

Every process that starts a ROS node here (tests, the demo pipeline, CI) must set,
before rclpy initialises, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
``FASTDDS_DEFAULT_PROFILES_FILE`` (the package ships a loopback-only Fast DDS
profile: UDP on 127.0.0.1 plus shared memory) and a ``ROS_DOMAIN_ID`` of its own.

Fast DDS's shared memory after a process is killed (SIGKILL): its segments stay in
/dev/shm (:func:`remove_stale_segments`, run by every node at start), and a live process's
input port can be removed under it while it listens, after which nothing sent to it
arrives and Fast DDS cannot open it again (:func:`release_orphaned_ports`, run by the
nodes when their inputs fall silent).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import re

PROFILE = Path(__file__).with_name("data") / "fastdds_loopback.xml"
SHM_DIR = Path("/dev/shm")
# a Fast DDS shared-memory segment (the memory a process's writers hand to readers) and the
# lock file its owner holds while it lives: fastdds_<16 hex digits>, fastdds_<...>_el
_SEGMENT_LOCK = re.compile(r"^fastdds_[0-9a-f]{16}_el$")
# a shared-memory port's lock (held by its listener) and its segment in /proc/self/maps
_PORT_LOCK = re.compile(r"/dev/shm/fastdds_port(\d+)_el")
_PORT_MAP = re.compile(r"/dev/shm/fastdds_port(\d+)( \(deleted\))?$")


def loopback_environment(domain_id: int | None = None, base: dict | None = None) -> dict:
    """A copy of ``base`` (default os.environ) with DDS confined to loopback.

    ``domain_id`` defaults to one derived from the process id (10..99), so that runs
    side by side do not hear each other.
    """
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else 10 + os.getpid() % 90)
    return env


def confine_this_process(domain_id: int | None = None) -> None:
    """Apply :func:`loopback_environment` to this process (call before rclpy.init)."""
    os.environ.update(loopback_environment(domain_id))


def _unlocked(path: Path) -> bool:
    """Whether nobody holds ``path``'s lock (flock: the kernel drops it when its holder dies)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # held: its owner lives
    finally:
        os.close(fd)  # drops our lock too
    return True


def remove_stale_segments(shm_dir: Path = SHM_DIR) -> list[str]:
    """Remove the Fast DDS shared-memory segments of processes that died; their names.

    Every Fast DDS participant creates segments (``fastdds_<id>``, a few hundred KB to the
    profile's 32 MB) and holds a lock on ``fastdds_<id>_el`` while it lives; a process
    ended by SIGKILL leaves both behind, and nothing removes a segment no reader used.
    A segment whose lock nobody holds has no owner: removed, as ``fastdds shm clean``
    does (that tool needs psutil, not installed here).  The lock is taken before the
    segment is made, so a segment being created is never taken for a dead one.  Ports
    (``fastdds_port<N>``) are left to Fast DDS, which resets a dead owner's port when
    the next participant opens that port number.
    """
    removed: list[str] = []
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return removed
    for name in names:
        if not _SEGMENT_LOCK.match(name):
            continue
        lock = Path(shm_dir) / name
        if not _unlocked(lock):
            continue
        for path in (lock.with_name(name[: -len("_el")]), lock):
            try:
                path.unlink()
            except OSError:
                continue
            removed.append(path.name)
    return removed


def orphaned_ports() -> list[tuple[int, int]]:
    """This process's Fast DDS shared-memory input ports whose segment was removed under it.

    (port number, the descriptor holding its ``fastdds_port<N>_el`` lock) for each port
    whose lock this process holds while every mapping it has of the port's segment
    ``fastdds_port<N>`` is of a deleted file: writers that open the port now get a new
    segment, which this process does not read.
    """
    held: dict[int, int] = {}
    try:
        fds = os.listdir("/proc/self/fd")
    except OSError:
        return []
    for name in fds:
        try:
            target = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            continue
        m = _PORT_LOCK.fullmatch(target)
        if m:
            held[int(m.group(1))] = int(name)
    if not held:
        return []
    live: set[int] = set()
    gone: set[int] = set()
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                m = _PORT_MAP.search(line.rstrip())
                if m:
                    (gone if m.group(2) else live).add(int(m.group(1)))
    except OSError:
        return []
    return [(port, fd) for port, fd in sorted(held.items()) if port in gone and port not in live]


def release_orphaned_ports() -> list[int]:
    """Release this process's locks on its input ports removed under it; their numbers.

    A port's listener holds ``fastdds_port<N>_el`` while it lives.  When another process
    removes the port's segment while it listens (Fast DDS resets a port it takes for a
    dead process's), writers that open port N get a new segment nobody reads, and every
    attempt of this process to open the port again fails with "Failed init_port
    fastdds_port<N>: open_and_lock_file failed", the old listener's lock being in the
    way.  Released, the next subscription opens the port afresh and reads what writers
    send.  The old listener keeps waiting on the removed segment, harmlessly.
    """
    released = []
    for port, fd in orphaned_ports():
        try:
            fcntl.flock(fd, fcntl.LOCK_UN)
        except OSError:
            continue
        released.append(port)
    return released
