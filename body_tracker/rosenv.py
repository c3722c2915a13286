# SPDX-License-Identifier: BSD-3-Clause
"""Keeping DDS on this machine.

Every process that starts a ROS node here (tests, the demo pipeline, CI) must set,
before rclpy initialises, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
``FASTDDS_DEFAULT_PROFILES_FILE`` (the package ships a loopback-only Fast DDS
profile: UDP on 127.0.0.1 plus shared memory) and a ``ROS_DOMAIN_ID`` of its own.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).with_name("data") / "fastdds_loopback.xml"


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
