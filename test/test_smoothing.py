# SPDX-License-Identifier: BSD-3-Clause
"""Smoothing the written joints over time (smoothing.py, ``track --smooth``)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from body_tracker.errors import InputError
from body_tracker.joints import read_joints
from body_tracker.offline import TrackJob, track
from body_tracker.smoothing import ensemble_mean, smooth_track, two_way
from body_tracker.synth import synthesize
from body_tracker.tracker import TrackerConfig


def test_no_smoothing_is_a_copy():
    p = np.random.default_rng(0).normal(size=(9, 15, 3))
    out = smooth_track(p, 0.0)
    assert np.array_equal(out, p) and out is not p


def test_a_straight_path_is_kept_and_noise_is_reduced():
    t = np.arange(60, dtype=float)
    line = np.stack([0.01 * t, -0.02 * t, 0.9 + 0 * t], axis=1)[:, None, :]  # (60, 1, 3)
    inner = slice(6, -6)  # the ends are held, so a moving path bends within 3 sigma of them
    assert np.allclose(smooth_track(line, 1.5)[inner], line[inner], atol=1e-9)
    wave = np.sin(2 * np.pi * t / 30.0)[:, None, None] * np.ones((1, 1, 3))
    noisy = wave + np.random.default_rng(1).normal(scale=0.05, size=wave.shape)
    before = np.abs(noisy - wave).mean()
    after = np.abs(smooth_track(noisy, 1.0) - wave).mean()
    assert after < 0.8 * before, (before, after)  # 0.71 here; white noise alone 0.53


def test_missing_values_take_no_part_and_stay_missing():
    p = np.zeros((7, 2, 3))
    p[:, 1] = np.nan  # a joint the model lacks
    p[:, 0, 0] = [0.0, 0.0, 0.0, 9.0, 1.0, 1.0, 1.0]
    p[3, 0, 0] = np.nan  # a frame without that joint
    out = smooth_track(p, 1.0)
    assert np.all(np.isnan(out[:, 1])) and np.isnan(out[3, 0, 0])
    assert np.all(np.isfinite(out[[0, 1, 2, 4, 5, 6], 0]))
    assert out[2, 0, 0] < 0.5 < out[4, 0, 0]  # the missing 9 never leaks in


@pytest.mark.parametrize("sigma", [-1.0, np.inf, np.nan])
def test_a_bad_sigma_is_refused(sigma):
    with pytest.raises(ValueError, match="sigma"):
        smooth_track(np.zeros((3, 15, 3)), sigma)


def _walk_job(tmp_path, out, **kw):
    """An 8-frame synthetic walk and a quick job tracking it, the estimates unsmoothed."""
    seq = synthesize(tmp_path / "seq", frames=8, seed=2, subject="04002", walk="slowWalk")
    cfg = TrackerConfig(model="lower_body", particles=150, layers=1, seed=3, threads=1)
    job = TrackJob(
        mobo=Path(seq.root),
        subject="04002",
        walk="slowWalk",
        cameras=list(seq.cameras),
        calib=Path(seq.calibration_path),
        init=Path(seq.truth_path),
        out=out,
        config=cfg,
        progress=False,
        smooth=0.0,
    )
    return seq, replace(job, **kw)


@pytest.mark.slow
def test_track_writes_the_smoothed_estimates(tmp_path):
    """The written CSV is the frames' estimates smoothed; ``smooth`` 0 writes them as they are."""
    seq, base = _walk_job(tmp_path, tmp_path / "raw.csv")
    track(base)
    track(replace(base, out=tmp_path / "smooth.csv", smooth=1.5))
    raw, smooth = read_joints(tmp_path / "raw.csv"), read_joints(tmp_path / "smooth.csv")
    assert np.array_equal(raw.frames, smooth.frames)
    assert np.allclose(
        smooth.positions, smooth_track(raw.positions, 1.5), atol=2e-6, equal_nan=True
    )
    assert not np.allclose(smooth.positions, raw.positions, atol=1e-4, equal_nan=True)


def test_two_way_weighs_each_joint_by_the_passes_spreads():
    f = np.zeros((4, 2, 3))
    b = np.ones((4, 2, 3))
    assert np.allclose(two_way(f, b), 0.5)  # without spreads, the plain mean
    vf = np.full((4, 2), 1.0)  # spreads wide enough that the passes agree (the gate: below)
    vb = np.full((4, 2), 1.0)
    vb[0, 0] = 3.0  # the backward pass is three times as spread: it counts a third as much
    out = two_way(f, b, vf, vb)
    assert (
        np.allclose(out[0, 0], 0.25) and np.allclose(out[1:], 0.5) and np.allclose(out[0, 1], 0.5)
    )
    # a spread of zero (every particle on one joint) is floored, not an infinite weight
    vf[2, 1] = 0.0
    assert np.all(np.isfinite(two_way(f, b, vf, vb)))


def test_two_way_takes_a_joint_one_pass_lacks_from_the_other():
    f = np.zeros((3, 2, 3))
    b = np.ones((3, 2, 3))
    f[1, 0] = np.nan
    b[:, 1] = np.nan
    f[2, 1] = np.nan  # both lack it there
    out = two_way(f, b, np.full((3, 2), 1.0), np.full((3, 2), 1.0))
    assert np.allclose(out[1, 0], 1.0) and np.allclose(out[[0, 1], 1], 0.0)
    assert np.all(np.isnan(out[2, 1])) and np.allclose(out[[0, 2], 0], 0.5)


def test_two_way_refuses_passes_of_different_shapes():
    with pytest.raises(ValueError, match="shape"):
        two_way(np.zeros((3, 2, 3)), np.zeros((4, 2, 3)))


def test_track_takes_the_models_islands_for_both_ways_only(tmp_path, monkeypatch):
    """``islands`` 0: a run tracked both ways takes settings.ISLANDS_BOTH_WAYS, one way 1."""
    from body_tracker import offline, settings

    monkeypatch.setitem(settings.ISLANDS_BOTH_WAYS, "lower_body", 2)
    islands = []

    class Recorded(offline.Tracker):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            islands.append(self.filter.islands)

    monkeypatch.setattr(offline, "Tracker", Recorded)
    _, base = _walk_job(tmp_path, tmp_path / "forward.csv", backward=False, frames=3)
    track(base)
    assert islands == [1]
    track(replace(base, out=tmp_path / "both.csv", backward=True))
    assert islands == [1, 2, 2]  # the forward pass and the backward one
    set_by_user = replace(base.config, islands=3)
    track(replace(base, out=tmp_path / "three.csv", backward=False, config=set_by_user))
    assert islands[-1] == 3


@pytest.mark.slow
def test_track_backward_runs_the_frames_back_and_combines_the_passes(
    tmp_path, capsys, monkeypatch
):
    """``backward`` tracks the frames again from the last back to the first.

    It starts from the forward estimate of the last frame, on the forward pass's floor,
    and writes the two passes combined; off, the forward pass alone is written.
    """
    from body_tracker import offline

    made = []

    class Recorded(offline.Tracker):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    seq, base = _walk_job(tmp_path, tmp_path / "forward.csv", backward=False)
    track(base)
    monkeypatch.setattr(offline, "Tracker", Recorded)
    track(replace(base, out=tmp_path / "both.csv", backward=True, progress=True))
    forward_tracker, backward_tracker = made
    assert backward_tracker.ground.height == forward_tracker.ground.height
    log = capsys.readouterr().err
    back = log[log.index("backward pass") :]
    frames = [
        int(line.split()[1].rstrip(":"))
        for line in back.splitlines()[1:]
        if line.startswith("frame ")
    ]
    assert frames[0] == 7 and frames[-1] == 0 and frames == sorted(frames, reverse=True), back
    fwd, both = read_joints(tmp_path / "forward.csv"), read_joints(tmp_path / "both.csv")
    truth = read_joints(seq.truth_path)
    assert np.array_equal(fwd.frames, both.frames)
    known = np.isfinite(fwd.positions)
    # the first frame: the forward pass is sure of the initial pose, so it decides
    assert np.nanmax(np.abs(both.row(0) - truth.row(0))) < 0.02
    # the last frame: the backward pass starts from the forward estimate there
    assert np.nanmax(np.abs(both.row(7) - fwd.row(7))) < 0.02
    # in between, the backward pass moves the written joints
    assert not np.allclose(both.positions[known], fwd.positions[known], atol=1e-4)


def test_two_way_keeps_the_forward_pass_where_the_passes_hold_different_modes():
    f = np.zeros((3, 2, 3))
    b = np.zeros((3, 2, 3))
    b[:, 0, 0] = [0.01, 0.2, 0.39]  # 0.2 m apart is five sigmas of 0.04 m: another mode
    var = np.full((3, 2), 0.02**2)  # each pass's spread 0.02 m, sum of variances 0.04^2 / 2
    out = two_way(f, b, var, var)
    assert np.allclose(out[0, 0], [0.005, 0, 0])  # close: the mean
    assert np.allclose(out[1:, 0], 0.0)  # apart: the forward pass's
    assert np.allclose(out[:, 1], 0.0)
    # the gate is the squared distance against the sum of the variances
    assert np.allclose(two_way(f, b, var, var, gate=200.0)[1, 0], [0.1, 0, 0])


def test_ensemble_mean_averages_the_runs_and_skips_a_joint_one_lacks():
    a = np.zeros((3, 2, 3))
    b = np.ones((3, 2, 3))
    c = np.full((3, 2, 3), 5.0)
    assert np.allclose(ensemble_mean([a, b, c]), 2.0)
    assert np.array_equal(ensemble_mean([b]), b)
    b[1, 0] = np.nan  # one run lost that joint there: the others' mean
    a[:, 1] = b[:, 1] = c[:, 1] = np.nan  # a joint no run has stays missing
    out = ensemble_mean([a, b, c])
    assert np.allclose(out[1, 0], 2.5) and np.allclose(out[[0, 2], 0], 2.0)
    assert np.all(np.isnan(out[:, 1]))
    with pytest.raises(ValueError, match="one run"):
        ensemble_mean([])


def test_track_runs_averages_independent_runs_of_their_own_seeds(tmp_path):
    """``runs`` 2 writes the mean of the job's run and one with the second run's seed.

    The first run keeps the job's seed (``runs`` 1 writes it alone); the second's seed
    is another stream fixed by it.  ``runs`` 0 takes the model's (settings.RUNS: the
    lower_body model's is 1).
    """
    from body_tracker.offline import _run_seed

    _, base = _walk_job(tmp_path, tmp_path / "one.csv", backward=False, frames=3, runs=1)
    track(base)
    other = replace(base.config, seed=_run_seed(base.config.seed, 1))
    track(replace(base, out=tmp_path / "other.csv", config=other))
    s = track(replace(base, out=tmp_path / "two.csv", runs=2))
    assert s.runs == 2 and s.frames == 3
    one, two = (read_joints(tmp_path / f"{n}.csv").positions for n in ("one", "two"))
    second = read_joints(tmp_path / "other.csv").positions
    assert not np.allclose(one, second, atol=1e-4, equal_nan=True)  # another seed, another run
    assert np.allclose(two, (one + second) / 2, atol=2e-6, equal_nan=True)
    by_model = track(replace(base, out=tmp_path / "by_model.csv", runs=0))
    assert by_model.runs == 1
    assert _run_seed(3, 1) != _run_seed(3, 2) and _run_seed(3, 1) != _run_seed(4, 1)
    with pytest.raises(InputError, match="--runs -1: at least 1"):
        track(replace(base, out=tmp_path / "none.csv", runs=-1))
