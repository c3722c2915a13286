# SPDX-License-Identifier: BSD-3-Clause
"""ApproximateTimeSync against message_filters' ApproximateTime policy.

ApproximateTimeSync: the properties message_filters' ApproximateTime policy is tested
for (exact sets, approximate sets within slop, shuffled arrival, a silent topic, spread
under slop, bounded queues, no reuse, monotonic output), plus jitter, dropped frames,
out-of-order stamps and a randomized property test.
"""

import numpy as np
import pytest

from body_tracker.timesync import ApproximateTimeSync, SyncedSet

MS = 1_000_000
PERIOD = 33 * MS


def feed(sync, events, flush=True):
    """All sets from ``events`` = [(stream, stamp, payload)], checking the queue bound."""
    out = []
    for stream, stamp, payload in events:
        out += sync.add(stream, stamp, payload)
        assert all(q <= sync.queue_size for q in sync.queued)
    if flush:
        out += sync.flush()
    return out


def instants(n, count, jitter=None, rng=None, drop=()):
    """Per-stream events of ``count`` true instants (payload = (stream, instant))."""
    streams = []
    for s in range(n):
        events = []
        for k in range(count):
            if (s, k) in drop:
                continue
            noise = int(rng.integers(-jitter, jitter + 1)) if jitter else 0
            events.append((s, k * PERIOD + noise, (s, k)))
        streams.append(events)
    return streams


def round_robin(streams):
    merged = []
    for group in zip(*streams):
        merged += group
    return merged


def check_invariants(sync, sets):
    n, slop = sync.num_streams, sync.slop_ns
    used = set()
    previous = None
    for s in sets:
        assert isinstance(s, SyncedSet)
        assert len(s.stamps_ns) == len(s.payloads) == n
        assert s.spread_ns <= slop
        assert s.stamp_ns == sorted(s.stamps_ns)[(n - 1) // 2]
        for p in s.payloads:
            assert id(p) not in used, "a message was used twice"
            used.add(id(p))
        if previous is not None:
            assert all(a < b for a, b in zip(previous.stamps_ns, s.stamps_ns)), "sets cross"
            assert previous.stamp_ns < s.stamp_ns
        previous = s
    st = sync.stats
    assert st.emitted == len(sets)
    for i in range(n):
        assert st.received[i] == len(sets) + st.dropped[i] + sync.queued[i]


# -- the policy's classic cases -----------------------------------------------------


def test_exact_match_is_emitted_as_soon_as_complete():
    sync = ApproximateTimeSync(3, slop_ns=MS, queue_size=5)
    for k in range(6):
        for s in range(3):
            out = sync.add(s, k * PERIOD, (s, k))
            if s < 2:
                assert out == []
            else:  # the last member completes the set: no latency for exact stamps
                assert len(out) == 1
                assert out[0].stamps_ns == (k * PERIOD,) * 3 and out[0].stamp_ns == k * PERIOD
                assert out[0].payloads == ((0, k), (1, k), (2, k))
    assert sync.stats.emitted == 6 and sync.stats.dropped == [0, 0, 0]
    assert sync.queued == [0, 0, 0]


def test_imperfect_match_picks_the_smallest_sets():
    # A:  a . x b . . c .
    # B:  . A . . . B . C      (time 0..7; slop wide open)
    sync = ApproximateTimeSync(2, slop_ns=100)
    events = [
        (0, 0, "a"),
        (1, 1, "A"),
        (0, 2, "x"),
        (0, 3, "b"),
        (1, 5, "B"),
        (0, 6, "c"),
        (1, 7, "C"),
    ]
    emitted_at, sets = [], []
    for stream, stamp, payload in events:
        for s in sync.add(stream, stamp, payload):
            emitted_at.append((stamp, s.payloads))
            sets.append(s)
    # (a, A) is proven optimal when x arrives; (c, B) beats (b, B) and (x, B)
    assert emitted_at == [(2, ("a", "A")), (6, ("c", "B"))]
    assert sync.stats.superseded == [2, 0]  # x and b
    assert sync.flush() == []  # C has no partner left
    check_invariants(sync, sets)


def test_single_stream_passes_everything_through():
    sync = ApproximateTimeSync(1, slop_ns=0)
    for k in range(5):
        (s,) = sync.add(0, k * PERIOD, k)
        assert s.payloads == (k,) and s.stamp_ns == k * PERIOD


def test_approximate_sets_within_slop_with_jitter(rng):
    jitter = 3 * MS
    sync = ApproximateTimeSync(4, slop_ns=2 * jitter, queue_size=5)
    sets = feed(sync, round_robin(instants(4, 50, jitter, rng)))
    check_invariants(sync, sets)
    assert [s.payloads[0][1] for s in sets] == list(range(50))
    assert all(p[1] == s.payloads[0][1] for s in sets for p in s.payloads)
    assert sync.stats.dropped == [0] * 4


def test_jittered_set_waits_for_proof_then_flush_emits_the_last():
    sync = ApproximateTimeSync(2, slop_ns=5 * MS)
    assert sync.add(0, 0, "a0") == []
    assert sync.add(1, 2 * MS, "b0") == []  # a later a could still be closer to b0
    (s,) = sync.add(0, PERIOD, "a1")  # ... this one is not: (a0, b0) is final
    assert s.payloads == ("a0", "b0")
    assert sync.add(1, PERIOD + MS, "b1") == []
    (s,) = sync.flush()
    assert s.payloads == ("a1", "b1")


def test_slop_is_inclusive():
    for spread, expected in ((5 * MS, 1), (5 * MS + 1, 0)):
        sync = ApproximateTimeSync(2, slop_ns=5 * MS)
        sync.add(0, 0, "a")
        sync.add(1, spread, "b")
        assert len(sync.flush()) == expected


def test_streams_further_apart_than_slop_give_nothing():
    sync = ApproximateTimeSync(2, slop_ns=5 * MS, queue_size=4)
    events = round_robin(
        [
            [(0, k * PERIOD, (0, k)) for k in range(20)],
            [(1, k * PERIOD + 10 * MS, (1, k)) for k in range(20)],
        ]
    )
    assert feed(sync, events) == []
    st = sync.stats
    assert st.superseded[0] + st.superseded[1] + st.overflow[0] + st.overflow[1] >= 38


# -- arrival order ------------------------------------------------------------------


def test_shuffled_arrival_across_streams_gives_every_true_set(rng):
    n, count = 3, 40
    streams = instants(n, count, 2 * MS, rng)
    for trial in range(20):
        # a random interleaving that keeps each stream's own order
        order = rng.permutation(np.repeat(np.arange(n), count))
        position = [0] * n
        events = []
        for s in order:
            events.append(streams[s][position[s]])
            position[s] += 1
        sync = ApproximateTimeSync(n, slop_ns=5 * MS, queue_size=count)
        sets = feed(sync, events)
        check_invariants(sync, sets)
        assert [s.payloads for s in sets] == [
            tuple((i, k) for i in range(n)) for k in range(count)
        ]


def test_lagging_stream_within_queue_gives_every_set(rng):
    streams = instants(3, 30, MS, rng)
    lag = 6  # stream 2 arrives six frames late
    events = []
    for k in range(30 + lag):
        if k < 30:
            events += [streams[0][k], streams[1][k]]
        if k >= lag:
            events.append(streams[2][k - lag])
    sync = ApproximateTimeSync(3, slop_ns=4 * MS, queue_size=lag + 2)
    sets = feed(sync, events)
    check_invariants(sync, sets)
    assert len(sets) == 30 and sync.stats.dropped == [0, 0, 0]


def test_silent_stream_gives_nothing_and_queues_stay_bounded():
    sync = ApproximateTimeSync(3, slop_ns=5 * MS, queue_size=4)
    events = round_robin(
        [
            [(0, k * PERIOD, (0, k)) for k in range(50)],
            [(1, k * PERIOD, (1, k)) for k in range(50)],
        ]
    )
    assert feed(sync, events) == []
    assert sync.queued == [4, 4, 0]
    st = sync.stats
    assert st.overflow == [46, 46, 0] and st.received == [50, 50, 0]
    assert st.incomplete_instants == 46  # a0+b0, a1+b1, ... each one instant
    check_invariants(sync, [])


def test_silent_stream_that_starts_later_is_picked_up():
    sync = ApproximateTimeSync(2, slop_ns=MS, queue_size=3)
    sets = feed(sync, [(0, k * PERIOD, (0, k)) for k in range(10)], flush=False)
    sets += feed(
        sync,
        round_robin(
            [
                [(0, k * PERIOD, (0, k)) for k in range(10, 15)],
                [(1, k * PERIOD, (1, k)) for k in range(10, 15)],
            ]
        ),
    )
    check_invariants(sync, sets)
    assert [s.stamp_ns for s in sets] == [k * PERIOD for k in range(10, 15)]


def test_dropped_frame_on_one_stream_skips_only_that_instant(rng):
    streams = instants(3, 12, MS, rng, drop={(1, 5)})
    events = [e for k in range(12) for s in range(3) for e in streams[s] if e[2] == (s, k)]
    sync = ApproximateTimeSync(3, slop_ns=4 * MS, queue_size=5)
    sets = feed(sync, events)
    check_invariants(sync, sets)
    assert [s.payloads[0][1] for s in sets] == [k for k in range(12) if k != 5]
    st = sync.stats
    assert st.superseded == [1, 0, 1]  # a5 and c5
    assert st.incomplete_instants == 1


def test_rate_bound_emits_jittered_sets_at_once():
    sync = ApproximateTimeSync(2, slop_ns=5 * MS, min_period_ns=PERIOD - 4 * MS)
    assert sync.add(0, 0, "a0") == []
    (s,) = sync.add(1, 2 * MS, "b0")  # no later a can come before 29 ms: (a0, b0) is best
    assert s.payloads == ("a0", "b0")
    assert sync.add(1, PERIOD - MS, "b1") == []
    (s,) = sync.add(0, PERIOD + MS, "a1")
    assert s.payloads == ("a1", "b1")


def test_rate_bound_keeps_sets_through_a_run_of_dropped_frames():
    dropped = range(8, 14)  # stream 0 loses six frames in a row; stream 1 is 1 ms late
    events = []
    for k in range(20):
        if k not in dropped:
            events.append((0, k * PERIOD, (0, k)))
        events.append((1, k * PERIOD + MS, (1, k)))
    complete = [k for k in range(20) if k not in dropped]
    results = {}
    for bound in (0, PERIOD - 2 * MS):
        sync = ApproximateTimeSync(2, slop_ns=4 * MS, queue_size=3, min_period_ns=bound)
        sets = feed(sync, events)
        check_invariants(sync, sets)
        results[bound] = [s.payloads[0][1] for s in sets]
    assert results[PERIOD - 2 * MS] == complete
    # without the bound, set 7 waits for a14 to be proven and the queue overflows first
    assert results[0] == [k for k in complete if k != 7]


def test_out_of_order_and_duplicate_stamps_are_rejected():
    sync = ApproximateTimeSync(2, slop_ns=MS)
    out = []
    out += sync.add(0, 0, "a0")
    out += sync.add(0, 2 * PERIOD, "a2")
    out += sync.add(0, PERIOD, "a1-late")  # older than a2: rejected
    out += sync.add(0, 2 * PERIOD, "a2-again")  # duplicate stamp: rejected
    out += sync.add(1, 0, "b0")
    out += sync.add(1, 2 * PERIOD, "b2")
    out += sync.flush()
    assert [s.payloads for s in out] == [("a0", "b0"), ("a2", "b2")]
    assert sync.stats.out_of_order == [2, 0]
    check_invariants(sync, out)


def test_reset_accepts_time_going_backwards():
    sync = ApproximateTimeSync(2, slop_ns=MS)
    feed(sync, [(0, 10 * PERIOD, "a"), (1, 10 * PERIOD, "b")])
    sync.add(0, 11 * PERIOD, "pending")
    sync.reset()
    assert sync.queued == [0, 0]
    sets = feed(sync, [(0, 0, "a0"), (1, 0, "b0")])
    assert [s.payloads for s in sets] == [("a0", "b0")]
    assert sync.stats.emitted == 2 and sync.stats.out_of_order == [0, 0]


def test_same_input_same_output(rng):
    streams = instants(3, 30, 4 * MS, rng, drop={(0, 3), (2, 7), (1, 8)})
    events = round_robin([s[:27] for s in streams])
    results = []
    for _ in range(2):
        sync = ApproximateTimeSync(3, slop_ns=6 * MS, queue_size=3)
        results.append([(s.stamps_ns, s.payloads) for s in feed(sync, events)])
    assert results[0] == results[1] and results[0]


def test_bad_arguments():
    for kwargs in (
        {"num_streams": 0, "slop_ns": 1},
        {"num_streams": 2, "slop_ns": -1},
        {"num_streams": 2, "slop_ns": 0.01},
        {"num_streams": 2, "slop_ns": 1, "queue_size": 0},
        {"num_streams": 2, "slop_ns": 1, "min_period_ns": [1]},
        {"num_streams": 2, "slop_ns": 1, "min_period_ns": -1},
    ):
        with pytest.raises(ValueError):
            ApproximateTimeSync(**kwargs)
    with pytest.raises(ValueError, match="stream index 2"):
        ApproximateTimeSync(2, 1).add(2, 0)


# -- randomized property test ---------------------------------------------------------


def _scenario(rng):
    """Random streams with jitter, drops, bogus out-of-order messages, random arrival.

    Returns (sync, events, complete instants or None when the scenario does not promise
    them, number of bogus messages, whether a stream is silent).
    """
    n = int(rng.integers(1, 6))
    count = int(rng.integers(10, 60))
    period = int(rng.integers(20, 50)) * MS
    jitter = int(rng.integers(0, period // 8))
    clean = rng.random() < 0.6  # slop separates instants: every complete one must come out
    if clean:
        slop = int(rng.integers(2 * jitter, period - 2 * jitter))
    else:
        slop = int(rng.integers(0, 2 * period))
    p_drop = float(rng.choice([0.0, 0.05, 0.2]))
    silent = n > 1 and rng.random() < 0.1
    delays = rng.integers(0, 4 * period, size=n)  # per-stream transport delay
    present = rng.random((n, count)) >= p_drop
    if silent:
        present[int(rng.integers(n))] = False
    events, bogus = [], 0
    for s in range(n):
        arrival = -np.inf
        for k in range(count):
            if not present[s, k]:
                continue
            stamp = k * period + int(rng.integers(-jitter, jitter + 1))
            arrival = max(arrival, stamp + delays[s] + rng.integers(0, period))
            events.append((arrival, s, stamp, ("real", s, k)))
            if rng.random() < 0.05:  # a stale message right behind it
                events.append((arrival, s, stamp - int(rng.integers(0, period)), ("bogus", s, k)))
                bogus += 1
    # a stable sort on arrival keeps a stream's own messages in their order
    order = sorted(range(len(events)), key=lambda i: events[i][0])
    events = [events[i][1:] for i in order]
    # how many messages a stream may have to hold: its lead over the slowest stream, and
    # without a rate bound also the longest run of frames another stream dropped (the
    # best set waits for that stream's next message to be proven optimal)
    lag = int(np.ceil((delays.max() - delays.min() + period + 2 * jitter) / period)) + 2
    bound = period - 2 * jitter if rng.random() < 0.5 else 0
    if not bound:
        gaps = [
            len(run)
            for row in present
            for run in "".join("x" if p else "." for p in row).split("x")
        ]
        lag += max(gaps)
    roomy = rng.random() < 0.7
    queue = int(rng.integers(lag + 2, lag + 6)) if roomy else int(rng.integers(1, lag + 2))
    sync = ApproximateTimeSync(n, slop_ns=slop, queue_size=queue, min_period_ns=bound)
    complete = None
    if clean and roomy:
        complete = [k for k in range(count) if present[:, k].all()]
    return sync, events, complete, bogus, silent


def test_random_scenarios_keep_every_invariant():
    rng = np.random.default_rng(20240611)
    promised = 0
    for _ in range(300):
        sync, events, complete, bogus, silent = _scenario(rng)
        sets = feed(sync, events)
        check_invariants(sync, sets)
        assert all(p[0] == "real" and p[1] == i for s in sets for i, p in enumerate(s.payloads))
        assert sum(sync.stats.out_of_order) == bogus
        if silent:
            assert sets == []
        if complete is not None:
            promised += 1
            assert [s.payloads[0][2] for s in sets] == complete
            assert all(len({p[2] for p in s.payloads}) == 1 for s in sets)
            assert silent or sum(sync.stats.overflow) == 0
    assert promised > 100


# -- time going back ------------------------------------------------------------------

from body_tracker.timesync import TimeJumpWatch  # noqa: E402


def test_a_short_loop_is_a_time_jump_and_nothing_is_lost():
    w = TimeJumpWatch(2, confirm=2, reset_after_ns=10**9)
    for k in range(20):  # 0.67 s: shorter than reset_after
        for s in range(2):
            assert w.offer(s, k * PERIOD, (s, k)).kind == "ok"
    assert w.offer(0, 0, "a0").kind == "held"
    assert w.offer(1, 0, "b0").kind == "held"
    v = w.offer(0, PERIOD, "a1")
    assert v.kind == "jump" and v.back_ns == 19 * PERIOD - PERIOD
    assert v.released == [(0, 0, "a0"), (1, 0, "b0"), (0, PERIOD, "a1")]
    assert w.offer(1, PERIOD, "b1").kind == "ok" and w.jumps == 1


def test_one_stray_old_message_is_dropped_not_a_jump():
    w = TimeJumpWatch(1, confirm=2, reset_after_ns=None)
    for k in range(5):
        w.offer(0, k * PERIOD)
    assert w.offer(0, PERIOD, "stray").kind == "held"
    v = w.offer(0, 5 * PERIOD, "next")
    assert v.kind == "ok" and v.discarded == 1 and w.strays == 1 and w.jumps == 0
    # two old ones that do not increase are strays too
    assert w.offer(0, 2 * PERIOD).kind == "held"
    assert w.offer(0, PERIOD).kind == "held"
    assert w.jumps == 0 and w.strays == 2


def test_far_future_stamps_then_normal_ones_reset_at_once_with_reset_after():
    w = TimeJumpWatch(1, confirm=5, reset_after_ns=10**9)
    w.offer(0, 10 * PERIOD)
    w.offer(0, 10**18)  # a clock gone wild
    v = w.offer(0, 11 * PERIOD)
    assert v.kind == "jump" and v.released == [(0, 11 * PERIOD, None)]


def test_held_messages_are_bounded():
    w = TimeJumpWatch(2, confirm=3, hold=3)
    w.offer(0, 10**12)
    for k in range(100):  # stream 0 goes back and forth forever
        w.offer(0, 10 * PERIOD - k)
        assert w.held <= 3
    with pytest.raises(ValueError):
        TimeJumpWatch(1, confirm=0)
    with pytest.raises(ValueError):
        TimeJumpWatch(1, confirm=3, hold=2)


def test_next_live_takes_the_newest_held_set_a_step_reaches():
    """Held sets tracked as live ones: after each step the newest set due by its end."""
    from body_tracker.timesync import next_live

    stamps = [0, 10, 20, 30, 40, 50]
    assert next_live(stamps, 0, 5) == 1  # none due yet: the next one
    assert next_live(stamps, 0, 10) == 1
    assert next_live(stamps, 0, 35) == 3  # 10, 20 and 30 are due: the newest, 30
    assert next_live(stamps, 3, 1000) == 5  # the last held set is always tracked
    assert next_live(stamps, 5, 1000) == 6  # past the end
    # a walk through: steps of 25 ns track 0, 20, 40, 50 (the last)
    i, order = 0, []
    while i < len(stamps):
        order.append(stamps[i])
        i = next_live(stamps, i, stamps[i] + 25)
    assert order == [0, 20, 40, 50]


def test_the_tracker_node_catches_up_on_held_sets_as_live_tracking_would():
    """Held sets: all of them with process_every_set, else the newest due after each step."""
    from types import SimpleNamespace

    pytest.importorskip("rclpy")
    from body_tracker.nodes.tracker import TrackerNode

    held = [(k * 10**8, None, None) for k in range(10)]  # ten sets 0.1 s apart

    def run(every: bool, step_s: float):
        node = SimpleNamespace(process_every_set=every, stats={"skipped": 0})
        done = []

        def track(stamp, msgs, images):
            done.append(stamp // 10**8)
            clock[0] += step_s

        TrackerNode._catch_up(node, held, track)
        return done, node.stats["skipped"]

    import body_tracker.nodes.tracker as mod

    clock = [0.0]
    real = mod.time.monotonic
    mod.time.monotonic = lambda: clock[0]
    try:
        assert run(True, 0.25) == (list(range(10)), 0)
        assert run(False, 0.25) == ([0, 2, 4, 6, 8, 9], 4)  # 0.25 s steps: every 2nd or so
        assert run(False, 0.05) == (list(range(10)), 0)  # faster than the sets: every one
    finally:
        mod.time.monotonic = real
