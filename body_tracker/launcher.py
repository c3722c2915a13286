# SPDX-License-Identifier: BSD-3-Clause
"""The nodes' executables: load a node, run it, and end quietly when stopped meanwhile.

A node's module imports rclpy, NumPy, OpenCV and numba when it is imported (a second
or more), before its ``main`` runs; a Ctrl-C in that time used to end the process with
a KeyboardInterrupt traceback from inside those imports.  The console scripts
(setup.py: ``tracker = body_tracker.launcher:tracker``, the same for ``synchronizer``
and ``replay``; colcon lays them out where ``ros2 run`` looks) start here instead: this
module imports nothing heavy, turns SIGINT and SIGTERM into KeyboardInterrupt while the
node loads and starts, and ends such a stop quietly with exit status 0, as a stop
signal ends a running node (:func:`body_tracker.nodes.common.run`, which installs its
own handlers once the node runs).

``python -m body_tracker.launcher <node> [--ros-args ...]`` does the same (the demo
pipeline and the tests start nodes so).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

NODES = ("tracker", "synchronizer", "replay")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def launch(name: str, args=None) -> int:
    """Import node ``name`` (one of :data:`NODES`) and run its ``main``; its exit status.

    A stop signal before the node runs (:func:`body_tracker.nodes.common.run` installs
    its own handlers then) ends the process with status 0 and nothing on stderr,
    whatever the interrupted import made of the KeyboardInterrupt: extensions turn it
    into an ImportError of their own (NumPy's "PyCapsule_Import could not import
    module", pybind11's "initialization failed") or swallow it as an optional import
    that failed, so the signal itself is remembered and decides.
    """
    if name not in NODES:
        raise ValueError(f"unknown node {name!r} (expected one of {', '.join(NODES)})")
    signalled: list[int] = []

    def on_stop(signum, frame):
        signalled.append(signum)
        raise KeyboardInterrupt

    previous = {}
    for sig in STOP_SIGNALS:
        try:
            previous[sig] = signal.signal(sig, on_stop)
        except ValueError:  # not the main thread: signals are not ours to handle
            break
    try:
        module = importlib.import_module(f"body_tracker.nodes.{name}")
        if signalled:  # an import swallowed it: do not run on what it left
            _stopped()
        return int(module.main(args) or 0)
    except BaseException:
        if signalled:
            _stopped()
        raise
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _stopped() -> None:
    """End the process now, status 0.

    Not by returning: an extension interrupted inside its own ``PyRun_*`` call while it
    loads (pybind11 does that) marks the interpreter as ended by an uncaught Ctrl-C,
    and an ordinary exit then kills the process with SIGINT after all.  Nothing needs
    cleaning up here: the node was never built.  (No typing.NoReturn: this module
    imports only what Python has loaded at start, so that it loads at once.)
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(0)


def tracker() -> int:
    """The ``tracker`` executable."""
    return launch("tracker")


def synchronizer() -> int:
    """The ``synchronizer`` executable."""
    return launch("synchronizer")


def replay() -> int:
    """The ``replay`` executable."""
    return launch("replay")


def main(argv=None) -> int:
    """``python -m body_tracker.launcher <node> [--ros-args ...]``."""
    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2 or argv[1] not in NODES:
        print(
            f"usage: python -m body_tracker.launcher {{{','.join(NODES)}}} [--ros-args ...]",
            file=sys.stderr,
        )
        return 2
    name = argv.pop(1)
    sys.argv[:] = argv  # rclpy reads the command line from sys.argv
    return launch(name)


if __name__ == "__main__":
    sys.exit(main())
