# SPDX-License-Identifier: BSD-3-Clause
"""Approximate-time matching of N message streams (ROS's "ApproximateTime" policy).

The synchronizer node feeds every message it receives, in arrival order, as
``add(stream_index, stamp_ns, payload)`` and publishes the sets it gets back.

What a set is
-------------
A set holds exactly one message of every stream, and the stamps of its members lie
within ``slop_ns`` of each other (``max - min <= slop_ns``, inclusive).  Every message
is used at most once, and sets never cross: on every stream each set's message is
later than the previous set's, so the sets' common stamps strictly increase too.

The algorithm
-------------
This is the ApproximateTime policy of ROS's message_filters, re-derived from its
definition rather than copied.  Among the queued messages, a *candidate* is the set of
the front (oldest) message of every stream; its *size* is the spread of its stamps.
The stream holding the candidate's latest message is the *pivot*.  The policy
enumerates candidates in the order of their earliest member, always moving the
earliest front out of the way (into a "past" list, so it can come back), and keeps
the smallest one.  It emits that best candidate as soon as no later candidate can be
smaller, which it knows when

- the earliest front is the pivot's own message (every candidate containing it has
  been seen), or
- the candidate under consideration already spans from the current best's end to the
  pivot's stamp: any later candidate contains that interval, so it cannot be smaller.

Without more knowledge a set is emitted once a message arrives that proves it
optimal, usually the next message of the earliest stream: with stamps exactly equal it
is emitted at once, with jitter about one frame period later.  ``min_period_ns`` (the
policy's inter-message lower bound) removes that wait: when a stream's queue runs dry
during the search, its next stamp is known to be at least its last one plus the
bound, and an optimistic "virtual" candidate built from that often proves the best
one optimal at once.  It also matters for bounded queues: a stream that drops several
frames in a row otherwise holds back a finished set while the other streams' queues
fill up, until overflow discards it.  The bound must be true (for a camera at f fps
with stamp jitter up to j, ``1/f - 2j``); a bound too large can only make a set
that is not the best one within slop come out, never an invalid one.
:meth:`ApproximateTimeSync.flush` emits what is left when the input ends (the end of a
bag).  The policy's age penalty (0 by default there) is left out.

Dropped messages
----------------
- ``out_of_order``: a stamp not later than the last accepted one of its stream is
  rejected on arrival (the policy needs each stream in stamp order; an equal stamp is
  a duplicate).  Call :meth:`ApproximateTimeSync.reset` when time jumps backwards on
  purpose (a replayed bag restarting).
- ``superseded``: a message that can no longer be part of any set: the earliest front
  while no candidate exists and the fronts span more than ``slop_ns`` (its partners
  are gone, e.g. a frame dropped on another stream), and messages moved past the best
  candidate when a better one is found.
- ``overflow``: a stream holding more than ``queue_size`` messages (queued and past
  together) loses its oldest; the current candidate is abandoned and the search
  restarts.  This keeps the queues bounded when a stream is silent.

``incomplete_instants`` counts groups of unused (superseded or overflowed) messages:
a dropped message starts a new instant unless its stamp lies within ``slop_ns`` of
the stamp that started the current one.  With messages arriving roughly in time order
that is the number of instants for which no set could be made; with heavily shuffled
arrival it is an estimate.

Stamps and units
----------------
Stamps and ``slop_ns`` are integer nanoseconds (``sec * 10**9 + nanosec`` of a ROS
header stamp), so every comparison is exact and the result deterministic; a node
with a ``slop`` parameter in seconds passes ``round(slop * 1e9)``.

A set's common stamp (``SyncedSet.stamp_ns``) is the lower median of its members'
stamps (the middle one, the lower middle for an even count).  It is always the stamp
of a real message, so a set in which most cameras agree gets exactly their stamp even
if one camera is late, and it strictly increases from set to set, so a tracker that
joins topics republished with it can match them exactly.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class SyncedSet:
    """One emitted set: ``payloads[i]`` and ``stamps_ns[i]`` come from stream ``i``."""

    stamp_ns: int
    stamps_ns: tuple[int, ...]
    payloads: tuple

    @property
    def spread_ns(self) -> int:
        return max(self.stamps_ns) - min(self.stamps_ns)


@dataclass
class SyncStats:
    """Counters, per stream where a list.

    Every received message ends up in exactly one of: an emitted set, ``overflow``,
    ``superseded``, ``out_of_order``, or still queued (:attr:`ApproximateTimeSync.queued`).
    """

    received: list[int]
    overflow: list[int]
    superseded: list[int]
    out_of_order: list[int]
    emitted: int = 0
    incomplete_instants: int = 0

    @property
    def dropped(self) -> list[int]:
        """All dropped messages of each stream."""
        return [a + b + c for a, b, c in zip(self.overflow, self.superseded, self.out_of_order)]


def _lower_median(values) -> int:
    ordered = sorted(values)
    return ordered[(len(ordered) - 1) // 2]


@dataclass
class _Search:
    """The best candidate found so far for the current pivot."""

    members: tuple  # (stamp, payload) per stream
    start: int
    end: int
    pivot: int  # the stream whose message fixed the search; kept for better candidates
    pivot_time: int


class ApproximateTimeSync:
    """Matches ``num_streams`` streams into sets; see the module docstring.

    ``add`` and ``flush`` return the sets they complete, oldest first (often none,
    sometimes several).  Arguments that make no sense raise ``ValueError``.
    """

    def __init__(
        self,
        num_streams: int,
        slop_ns: int,
        queue_size: int = 10,
        min_period_ns: int | list[int] = 0,
    ):
        if not isinstance(num_streams, int) or num_streams < 1:
            raise ValueError(f"num_streams must be an integer >= 1, not {num_streams!r}")
        if not isinstance(slop_ns, int) or slop_ns < 0:
            raise ValueError(f"slop_ns must be an integer >= 0 (nanoseconds), not {slop_ns!r}")
        if not isinstance(queue_size, int) or queue_size < 1:
            raise ValueError(f"queue_size must be an integer >= 1, not {queue_size!r}")
        bounds = (
            [min_period_ns] * num_streams
            if isinstance(min_period_ns, int)
            else list(min_period_ns)
        )
        if len(bounds) != num_streams or not all(isinstance(b, int) and b >= 0 for b in bounds):
            raise ValueError(
                f"min_period_ns must be an integer >= 0 (nanoseconds) or one per "
                f"stream, not {min_period_ns!r}"
            )
        self.min_period_ns = bounds
        self.num_streams = num_streams
        self.slop_ns = slop_ns
        self.queue_size = queue_size
        self._stats = SyncStats(
            [0] * num_streams, [0] * num_streams, [0] * num_streams, [0] * num_streams
        )
        self._clear()

    def _clear(self) -> None:
        n = self.num_streams
        self._queues: list[deque] = [deque() for _ in range(n)]
        self._past: list[list] = [[] for _ in range(n)]
        self._has_dropped = [False] * n
        self._non_empty = 0
        self._search: _Search | None = None
        self._last_stamp: list[int | None] = [None] * n
        self._instant_anchor: int | None = None
        self._out: list[SyncedSet] = []

    # -- public interface ---------------------------------------------------------

    @property
    def stats(self) -> SyncStats:
        """A snapshot of the counters."""
        s = self._stats
        return SyncStats(
            list(s.received),
            list(s.overflow),
            list(s.superseded),
            list(s.out_of_order),
            s.emitted,
            s.incomplete_instants,
        )

    @property
    def queued(self) -> list[int]:
        """Messages each stream holds now (never more than ``queue_size``)."""
        return [len(q) + len(p) for q, p in zip(self._queues, self._past)]

    def add(self, stream: int, stamp_ns: int, payload=None) -> list[SyncedSet]:
        """Offer one message of ``stream``; returns the sets this completes."""
        if not 0 <= stream < self.num_streams:
            raise ValueError(f"stream index {stream} out of range (0..{self.num_streams - 1})")
        stamp = int(stamp_ns)
        self._stats.received[stream] += 1
        last = self._last_stamp[stream]
        if last is not None and stamp <= last:
            self._stats.out_of_order[stream] += 1
            return []
        self._last_stamp[stream] = stamp
        queue = self._queues[stream]
        queue.append((stamp, payload))
        if len(queue) == 1:
            self._non_empty += 1
            if self._non_empty == self.num_streams:
                self._process()
        if len(queue) + len(self._past[stream]) > self.queue_size:
            self._recover()
            self._drop(stream, queue.popleft(), self._stats.overflow)
            self._has_dropped[stream] = True
            if self._search is not None:
                self._search = None
                self._process()
        return self._take_output()

    def flush(self) -> list[SyncedSet]:
        """Emit what the input so far allows, as if no message will ever come again.

        Call it at the end of the input: the best pending candidate is then final, and
        emitting it may let the remaining queued messages form further sets.
        """
        while self._search is not None:
            self._publish()
            self._process()
        return self._take_output()

    def reset(self) -> None:
        """Forget every queued message and the last stamps (counters are kept)."""
        self._clear()

    # -- the policy -----------------------------------------------------------------

    def _take_output(self) -> list[SyncedSet]:
        out, self._out = self._out, []
        return out

    @staticmethod
    def _bounds(times: list[int]) -> tuple[int, int, int, int]:
        """(start index, start stamp, end index, end stamp) of one stamp per stream.

        Ties: the start is the first stream with the earliest stamp, the end the last
        stream with the latest, so the pivot of an exact set is the last stream and the
        set is emitted as soon as its first member is moved aside.
        """
        start_i = end_i = 0
        start_t = end_t = times[0]
        for i in range(1, len(times)):
            t = times[i]
            if t < start_t:
                start_i, start_t = i, t
            if t >= end_t:
                end_i, end_t = i, t
        return start_i, start_t, end_i, end_t

    def _process(self) -> None:
        while self._non_empty == self.num_streams:
            start_i, start_t, end_i, end_t = self._bounds([q[0][0] for q in self._queues])
            for i in range(self.num_streams):
                if i != end_i:
                    # no message dropped from stream i could have beaten the ones queued
                    self._has_dropped[i] = False
            search = self._search
            if search is None:
                if end_t - start_t > self.slop_ns or self._has_dropped[end_i]:
                    # too wide to be a set (the start's partners are gone), or the pivot
                    # stream lost a message that might have made a better one
                    self._drop(start_i, self._pop_front(start_i), self._stats.superseded)
                    continue
                search = self._search = self._new_candidate(start_t, end_t, end_i, end_t)
            elif end_t - search.end < start_t - search.start:
                # strictly smaller than the best so far (and so within slop too)
                search = self._search = self._new_candidate(
                    start_t, end_t, search.pivot, search.pivot_time
                )
            self._past[start_i].append(self._pop_front(start_i))
            if start_i == search.pivot or end_t - search.end >= search.pivot_time - search.start:
                # every candidate with the pivot's message seen, or any later one contains
                # [pivot_time, end_t], which is already wider than the best
                self._publish()
            elif self._non_empty < self.num_streams:
                self._virtual_search(search)

    def _virtual_search(self, search: _Search) -> None:
        """Try to prove the best candidate optimal before more messages arrive.

        An empty stream's next stamp is at least its last one plus its min_period (and
        at least the pivot's stamp, the least it could be to matter), so the search goes
        on with those optimistic stamps.  Publish if even they cannot beat the best;
        otherwise undo the moves made here and wait for messages.
        """
        moved = [0] * self.num_streams
        while True:
            times = [
                q[0][0] if q else max(p[-1][0] + b, search.pivot_time)
                for q, p, b in zip(self._queues, self._past, self.min_period_ns)
            ]
            start_i, start_t, _, end_t = self._bounds(times)
            if end_t - search.end >= search.pivot_time - search.start:
                self._publish()
                return
            if end_t - search.end < start_t - search.start:
                for queue, past, count in zip(self._queues, self._past, moved):
                    for _ in range(count):
                        queue.appendleft(past.pop())
                self._non_empty = sum(1 for q in self._queues if q)
                return
            # start_t < pivot_time here, so stream start_i has a real message in front
            self._past[start_i].append(self._pop_front(start_i))
            moved[start_i] += 1

    def _new_candidate(self, start_t: int, end_t: int, pivot: int, pivot_time: int) -> _Search:
        """The fronts as the best candidate; what was moved aside before is superseded."""
        for i, past in enumerate(self._past):
            for msg in past:
                self._drop(i, msg, self._stats.superseded)
            past.clear()
        return _Search(tuple(q[0] for q in self._queues), start_t, end_t, pivot, pivot_time)

    def _publish(self) -> None:
        assert self._search is not None  # called with a complete search only
        members = self._search.members
        stamps = tuple(m[0] for m in members)
        self._out.append(SyncedSet(_lower_median(stamps), stamps, tuple(m[1] for m in members)))
        self._stats.emitted += 1
        self._search = None
        self._recover()
        # the candidate is the front of every queue again: remove it
        for queue in self._queues:
            queue.popleft()
            if not queue:
                self._non_empty -= 1

    def _recover(self) -> None:
        """Put the messages moved aside back in front of their queues."""
        self._non_empty = 0
        for queue, past in zip(self._queues, self._past):
            queue.extendleft(reversed(past))
            past.clear()
            if queue:
                self._non_empty += 1

    def _pop_front(self, i: int):
        queue = self._queues[i]
        msg = queue.popleft()
        if not queue:
            self._non_empty -= 1
        return msg

    def _drop(self, stream: int, msg, counter: list[int]) -> None:
        """Count an unused message in ``counter`` (overflow or superseded)."""
        counter[stream] += 1
        stamp = msg[0]
        if self._instant_anchor is None or abs(stamp - self._instant_anchor) > self.slop_ns:
            self._instant_anchor = stamp
            self._stats.incomplete_instants += 1


# -- time going back ------------------------------------------------------------------


@dataclass
class JumpVerdict:
    """What :meth:`TimeJumpWatch.offer` decided about one message.

    ``kind`` is ``"ok"`` (in order: use ``released``, this message), ``"held"`` (older
    than its stream's last: kept aside until it proves a time jump or a stray) or
    ``"jump"`` (time went back: start afresh, then use ``released``, every held message
    of every stream in stamp order).  ``back_ns`` is how far back the stamp went and
    ``discarded`` how many held messages this verdict threw away as strays.
    """

    kind: str
    released: list  # (stream, stamp_ns, payload)
    back_ns: int = 0
    discarded: int = 0


class TimeJumpWatch:
    """Tells time going back from a stray old message.

    Tells time going back (a looping replay, a restarted bag or camera, a burst of
    far-future stamps followed by normal ones) from a stray old message.

    The rule, per stream: a message not later than the stream's last accepted one is
    held.  ``confirm`` held messages in a row, each later than the one before, mean
    the source's time went back (a loop of any length, even one shorter than
    ``reset_after_ns``); so does one message more than ``reset_after_ns`` older than
    the last (when given).  A message in order on that stream instead proves the
    held ones were strays: they are discarded.  Holding is bounded by ``hold`` per
    stream (the oldest goes first), so a stream that keeps going back and forth never
    grows memory.  After a jump every stream starts afresh.
    """

    def __init__(
        self, num_streams: int, confirm: int = 2, reset_after_ns: int | None = None, hold: int = 10
    ):
        if not isinstance(confirm, int) or confirm < 1:
            raise ValueError(f"confirm must be an integer >= 1, not {confirm!r}")
        if not isinstance(hold, int) or hold < confirm:
            raise ValueError(f"hold must be an integer >= confirm ({confirm}), not {hold!r}")
        self.num_streams = num_streams
        self.confirm = confirm
        self.reset_after_ns = reset_after_ns
        self.hold = hold
        self.last: list[int | None] = [None] * num_streams
        self._held: list[list] = [[] for _ in range(num_streams)]
        self.jumps = 0
        self.strays = 0
        self.hold_overflow = 0

    @property
    def held(self) -> int:
        return sum(len(h) for h in self._held)

    def offer(self, stream: int, stamp_ns: int, payload=None) -> JumpVerdict:
        stamp = int(stamp_ns)
        last = self.last[stream]
        held = self._held[stream]
        if last is None or stamp > last:
            discarded = len(held)
            self.strays += discarded
            held.clear()
            self.last[stream] = stamp
            return JumpVerdict("ok", [(stream, stamp, payload)], discarded=discarded)
        discarded = 0
        if held and stamp <= held[-1][0]:  # not a new time line either: the held ones were strays
            discarded = len(held)
            self.strays += discarded
            held.clear()
        held.append((stamp, payload))
        if len(held) > self.hold:
            held.pop(0)
            self.hold_overflow += 1
        back = last - stamp
        if len(held) >= self.confirm or (
            self.reset_after_ns is not None and back > self.reset_after_ns
        ):
            released = sorted(
                ((s, t, p) for s, h in enumerate(self._held) for t, p in h),
                key=lambda m: (m[1], m[0]),
            )
            self.jumps += 1
            self.last = [None] * self.num_streams
            for h in self._held:
                h.clear()
            for s, t, _ in released:
                prev = self.last[s]
                self.last[s] = t if prev is None else max(prev, t)
            return JumpVerdict("jump", released, back_ns=back, discarded=discarded)
        return JumpVerdict("held", [], back_ns=back, discarded=discarded)

    def reset(self) -> None:
        self.last = [None] * self.num_streams
        for h in self._held:
            h.clear()


def next_live(stamps, i: int, due_ns: int) -> int:
    """The held set a live tracker takes after set ``i``: the newest one due by ``due_ns``.

    ``stamps`` (ns, ascending) are sets held while nothing was tracked (the tracker
    node's background or automatic-start sets).  Tracking them as live sets would have
    been tracked, each step ends at ``due_ns`` (set ``i``'s stamp plus the step's
    duration) and takes the newest set stamped by then, or the next one where none is.
    Returns its index (``len(stamps)`` past the end).
    """
    j = i + 1
    while j + 1 < len(stamps) and stamps[j + 1] <= due_ns:
        j += 1
    return min(j, len(stamps))
