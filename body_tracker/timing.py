# SPDX-License-Identifier: BSD-3-Clause
"""Where a tracker step spends its time: wall and CPU seconds per named phase.

A :class:`PhaseTimes` is handed down the tracker's call tree; each part of a step opens
a phase (``with times.phase("maps"): ...``).  Phases nest, and each keeps its
*exclusive* time: the seconds a nested phase takes are taken out of the phase around
it, so the phases of one step add up to the step.  CPU time is the process's (every
thread's), so a phase whose work runs in a pool counts all of that pool's work while it
waits for it, and work other threads do meanwhile too: profile with one thread for
figures that add up per phase.

The cost of a phase is two clock reads at each end, a few microseconds: the tracker
always keeps one, and ``body-tracker bench --capture`` prints it.
"""

from __future__ import annotations

from contextlib import contextmanager, nullcontext
import time


class PhaseTimes:
    """Accumulated exclusive wall and CPU seconds and call counts, per phase name."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[float]] = []  # per open phase: [nested wall, nested cpu]

    @contextmanager
    def phase(self, name: str):
        w0, c0 = time.perf_counter(), time.process_time()
        self._stack.append([0.0, 0.0])
        try:
            yield
        finally:
            nested_w, nested_c = self._stack.pop()
            dw, dc = time.perf_counter() - w0, time.process_time() - c0
            self.wall[name] = self.wall.get(name, 0.0) + dw - nested_w
            self.cpu[name] = self.cpu.get(name, 0.0) + dc - nested_c
            self.calls[name] = self.calls.get(name, 0) + 1
            if self._stack:  # this phase's whole time is nested in the one around it
                self._stack[-1][0] += dw
                self._stack[-1][1] += dc

    def reset(self) -> None:
        """Forget what was counted (an open phase still adds its time when it ends)."""
        self.wall, self.cpu, self.calls = {}, {}, {}

    def snapshot(self) -> dict:
        """``{phase: (wall s, cpu s, calls)}`` counted so far."""
        return {k: (self.wall[k], self.cpu[k], self.calls[k]) for k in self.wall}


def untimed(name: str):
    """A phase of no account (what :meth:`PhaseTimes.phase` is where nobody counts)."""
    return nullcontext()
