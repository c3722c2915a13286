# SPDX-License-Identifier: BSD-3-Clause
"""Smoothing the written joints over time (smoothing.py, ``track --smooth``)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from body_tracker.joints import read_joints
from body_tracker.offline import TrackJob, track
from body_tracker.smoothing import smooth_track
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


@pytest.mark.slow
def test_track_writes_the_smoothed_estimates(tmp_path):
    """The written CSV is the frames' estimates smoothed; ``smooth`` 0 writes them as they are."""
    seq = synthesize(tmp_path / "seq", frames=8, seed=2, subject="04002", walk="slowWalk")
    cfg = TrackerConfig(model="lower_body", particles=150, layers=1, seed=3, threads=1)
    base = TrackJob(
        mobo=Path(seq.root),
        subject="04002",
        walk="slowWalk",
        cameras=list(seq.cameras),
        calib=Path(seq.calibration_path),
        init=Path(seq.truth_path),
        out=tmp_path / "raw.csv",
        config=cfg,
        progress=False,
        smooth=0.0,
    )
    track(base)
    track(replace(base, out=tmp_path / "smooth.csv", smooth=1.5))
    raw, smooth = read_joints(tmp_path / "raw.csv"), read_joints(tmp_path / "smooth.csv")
    assert np.array_equal(raw.frames, smooth.frames)
    assert np.allclose(
        smooth.positions, smooth_track(raw.positions, 1.5), atol=2e-6, equal_nan=True
    )
    assert not np.allclose(smooth.positions, raw.positions, atol=1e-4, equal_nan=True)
