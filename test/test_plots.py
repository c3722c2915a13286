# SPDX-License-Identifier: BSD-3-Clause
"""Pictures of a tracked sequence (body_tracker.plots, ``track --plots``)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES, build_model
from body_tracker.joints import JointTrack
from body_tracker.plots import (
    draw_skeletons,
    error_plot,
    joint_errors,
    views,
    write_error_plot,
    write_gif,
)


def test_error_plot_draws_each_joint_and_the_mean(tmp_path):
    frames = np.arange(20)
    err = np.tile(np.linspace(10, 150, len(JOINT_NAMES)), (20, 1))
    err[5:8, 3] = np.nan  # an unknown stretch is a gap, not an error
    img = error_plot(frames, err, title="t")
    assert img.shape == (560, 1100, 3) and img.dtype == np.uint8
    blank = error_plot(frames, np.full_like(err, np.nan))
    assert (img != 255).sum() > (blank != 255).sum() + 5000
    # the thick black mean line (the mean is 80 of a 0..~160 axis) crosses the middle column
    col = img[:, 64 + (1100 - 64 - 210) // 2]
    assert np.any(np.all(col < 40, axis=1))


def test_joint_errors_match_frames():
    a = np.zeros((3, 15, 3))
    b = np.zeros((2, 15, 3))
    b[1, :, 0] = 0.1
    frames, err = joint_errors(JointTrack(np.array([0, 1, 2]), a), JointTrack(np.array([0, 2]), b))
    np.testing.assert_array_equal(frames, [0, 2])
    np.testing.assert_allclose(err[1], 100.0)
    assert err.shape == (2, 15)


def test_skeletons_are_drawn_where_the_joints_project(camera):
    model = build_model("walking")
    s = model.neutral_state()
    s[2] = 0.95
    joints = model.joint_positions(s[None])[0]
    img = np.zeros((camera.height, camera.width, 3), np.uint8)
    out = draw_skeletons(img, camera, joints, joints + np.array([0.3, 0, 0]))
    px = camera.project(joints[:1])[0].round().astype(int)
    assert out[px[1], px[0]].any()
    assert (out[..., 1] > 100).sum() > 200 and (out[..., 2] > 100).sum() > 200  # both colours


def test_views_and_gif_round_trip(tmp_path, three_cameras):
    model = build_model("walking")
    s = model.neutral_state()
    s[2] = 0.95
    joints = model.joint_positions(s[None])[0]
    pics = []
    for k in range(3):
        imgs = [np.full((c.height, c.width, 3), 40 * k, np.uint8) for c in three_cameras]
        pics.append(views(imgs, three_cameras, joints, None, k, height=120))
    assert len({p.shape for p in pics}) == 1 and pics[0].shape[0] == 120
    write_gif(tmp_path / "v.gif", pics, fps=5)
    if hasattr(cv2, "imreadanimation"):
        ok, anim = cv2.imreadanimation(str(tmp_path / "v.gif"))
        assert ok and len(anim.frames) == 3
    else:
        assert (tmp_path / "v.gif").stat().st_size > 1000
    with pytest.raises(ValueError):
        write_gif(tmp_path / "none.gif", [])


def test_write_error_plot(tmp_path):
    t = JointTrack(np.arange(5), np.zeros((5, 15, 3)))
    r = JointTrack(np.arange(5), np.full((5, 15, 3), 0.01))
    frames, err = write_error_plot(tmp_path / "e.png", r, t)
    assert cv2.imread(str(tmp_path / "e.png")) is not None
    np.testing.assert_allclose(err, np.sqrt(3) * 10.0)


@pytest.mark.slow
def test_track_plots_writes_the_error_plot_and_the_gif(tmp_path):
    from body_tracker.cli import main
    from body_tracker.synth import synthesize

    r = synthesize(tmp_path / "seq", frames=3, seed=2)
    out = tmp_path / "plots"
    rc = main(
        [
            "track",
            "--mobo",
            str(r.root),
            "--subject",
            r.subject,
            "--walk",
            r.walk,
            "--cameras",
            ",".join(r.cameras),
            "--calib",
            str(r.calibration_path),
            "--init",
            str(r.truth_path),
            "--out",
            str(tmp_path / "res.csv"),
            "--model",
            "lower_body",
            "--particles",
            "30",
            "--layers",
            "1",
            "--quiet",
            "--plots",
            str(out),
        ]
    )
    assert rc == 0
    assert cv2.imread(str(out / "errors.png")) is not None
    assert (out / "views.gif").stat().st_size > 10000
    assert sorted(p.name for p in out.glob("eccentricity_*.png")) == [
        "eccentricity_00001.png",
        "eccentricity_00002.png",
    ]
