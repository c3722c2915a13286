# SPDX-License-Identifier: BSD-3-Clause
"""Body shape from the silhouettes (body_tracker.shape): limb radii fitted at start-up."""

from __future__ import annotations

import numpy as np
import pytest

from body_tracker.background import person_masks
from body_tracker.body import build_model
from body_tracker.shape import LIMITS, fit_shape, foreground, scan_ratios, with_radius_scale
from body_tracker.tracker import Tracker, TrackerConfig

TRUE_SCALE = np.array(
    [1.35, 1.35, 1.35, 1.35, 0.85, 1.2, 1.1, 1.3, 1.1, 1.3, 1.2, 1.2]
)  # the full model's limbs (the feet last)


def _standing(model):
    """Arms away from the torso, legs apart: most scan lines see one limb."""
    s = model.neutral_state()
    s[model.dof_index("z")] = 0.95
    s[model.dof_index("yaw")] = -np.pi / 2  # facing the first camera
    for side in ("right", "left"):
        s[model.dof_index(f"{side}_shoulder_abduction")] = 0.5
        s[model.dof_index(f"{side}_hip_abduction")] = 0.4
    return s


def _scene(model, state, cameras, scale, stripes=False):
    """Frames holding the model's silhouette at radii x ``scale`` on a black background."""
    wide = with_radius_scale(model, scale)
    frames, backgrounds = [], []
    for cam in cameras:
        m = person_masks(wide, state[None], cam, 1.0, 0.0, extremities=False)[0]
        img = np.zeros((cam.height, cam.width, 3), np.uint8)
        img[m] = (200, 180, 160)
        if stripes:  # clothes with stripes of the background's colour (holes in the foreground)
            img[::9] = 0
        frames.append(img)
        backgrounds.append(np.zeros_like(img))
    return frames, backgrounds


@pytest.mark.parametrize("stripes", [False, True])
def test_fitted_widths_match_the_silhouette(three_cameras, stripes):
    """The fitted limb widths match the silhouette, with plain and striped clothes.

    Bound: after the fit every limb's median width is within 10 % of the silhouette's
    in the views that measure it, and each fitted scale within 12 % of the true one (measured
    0.6-9.4 % over, most where a forearm is 3 pixels wide; 0.6-4.6 % with striped clothes); the
    stature model was up to 35 % narrower.
    """
    model = build_model("full")
    state = _standing(model)
    frames, bgs = _scene(model, state, three_cameras, TRUE_SCALE, stripes)
    fit = fit_shape(model, state, three_cameras, frames, bgs)
    fitted = with_radius_scale(model, fit.scale)
    off = []
    for li, name in enumerate(model.limb_names):
        before, after = [], []
        for cam, img, bg in zip(three_cameras, frames, bgs):
            mask = foreground(img, bg, 0.12)
            before.append(scan_ratios(model, state, cam, mask)[li])
            after.append(scan_ratios(fitted, state, cam, mask)[li])
        before, after = np.concatenate(before), np.concatenate(after)
        assert after.size >= 3, name
        assert abs(np.median(after) - 1.0) < 0.10, (name, np.median(after), fit.scale[li])
        off.append(abs(np.median(before) - 1.0))
    assert max(off) > 0.25  # the stature model was off
    np.testing.assert_allclose(fit.scale, TRUE_SCALE, rtol=0.12)


def test_the_spines_two_trunk_halves_share_one_fitted_scale(three_cameras):
    """With the spine (``spine: true``) the chest pools its scan lines with the torso's.

    The arms and the head hide most of the chest from the scan lines (two lines here):
    alone it would keep the stature radii while the torso below it is fitted.
    """
    model = build_model("full", spine=True)
    state = _standing(model)
    scale = np.append(TRUE_SCALE, TRUE_SCALE[model.limb_names.index("torso")])
    frames, bgs = _scene(model, state, three_cameras, scale)
    fit = fit_shape(model, state, three_cameras, frames, bgs)
    torso, chest = model.limb_names.index("torso"), model.limb_names.index("chest")
    assert fit.lines[chest] < fit.lines[torso]
    assert fit.scale[chest] == fit.scale[torso]
    assert abs(fit.scale[torso] - scale[torso]) < 0.1
    wide = with_radius_scale(model, fit.scale)
    assert wide.has_spine and wide.limb_names == model.limb_names
    cfg = TrackerConfig(model="full", spine=True, particles=10, measurements=("edge",))
    assert Tracker(cfg, three_cameras, model.joint_positions(state[None])[0]).model.has_spine


def test_no_silhouette_keeps_the_stature_radii(three_cameras):
    model = build_model("full")
    state = _standing(model)
    blank = [np.zeros((c.height, c.width, 3), np.uint8) for c in three_cameras]
    fit = fit_shape(model, state, three_cameras, blank, blank)
    np.testing.assert_array_equal(fit.scale, 1.0)
    assert np.all(fit.lines == 0)


def test_scale_is_clipped(three_cameras):
    model = build_model("full")
    state = _standing(model)
    frames, bgs = _scene(model, state, three_cameras, 2.8)
    fit = fit_shape(model, state, three_cameras, frames, bgs)
    assert np.all(fit.scale <= LIMITS[1] + 1e-12) and np.all(fit.scale >= LIMITS[0] - 1e-12)


def test_radius_scale_keeps_kinematics_and_limits(three_cameras):
    model = build_model("full", limits="anatomical")
    wide = with_radius_scale(model, 1.5, limits="anatomical")
    s = model.neutral_state()
    np.testing.assert_allclose(wide.joint_positions(s[None]), model.joint_positions(s[None]))
    np.testing.assert_array_equal(wide.low, model.low)
    np.testing.assert_allclose(
        wide.limb_geometry(s[None]).radii0, 1.5 * model.limb_geometry(s[None]).radii0
    )
    # every limb keeps its axis, the feet (no segment of their own in the shape) included
    np.testing.assert_allclose(wide.limb_geometry(s[None]).end, model.limb_geometry(s[None]).end)
    assert "right_sole" in wide.limb_names
    legs = build_model("lower_body", torso=False)
    assert with_radius_scale(legs, 1.2, torso=False).name == legs.name


def test_tracker_fits_the_shape_on_the_first_frame(three_cameras):
    model = build_model("full")
    state = _standing(model)
    joints = model.joint_positions(state[None])[0]
    frames, bgs = _scene(model, state, three_cameras, TRUE_SCALE)
    cfg = TrackerConfig(
        model="full",
        particles=20,
        measurements=("edge", "background"),
        shape="fit",
        recovery=TrackerConfig().recovery,
    )
    tr = Tracker(cfg, three_cameras, joints, bgs)
    before = tr.model.limb_geometry(tr.initial_state[None]).radii0.copy()
    tr.step(frames)
    tr.step(frames)
    assert tr.shape_fit is not None
    after = tr.model.limb_geometry(tr.initial_state[None]).radii0
    ratio = after[:, 0] / before[:, 0]
    np.testing.assert_allclose(ratio, tr.shape_fit.scale)
    assert abs(ratio[tr.model.limb_names.index("right_calf")] - 1.35) < 0.1


def test_fit_needs_backgrounds(three_cameras):
    from body_tracker.errors import InputError

    model = build_model("full")
    joints = model.joint_positions(_standing(model)[None])[0]
    cfg = TrackerConfig(model="full", particles=10, measurements=("edge",), shape="fit")
    tr = Tracker(cfg, three_cameras, joints)
    with pytest.raises(InputError, match="shape"):
        tr.step([np.zeros((c.height, c.width, 3), np.uint8) for c in three_cameras])
    with pytest.raises(InputError, match="shape"):
        TrackerConfig(shape="tall").validate()


def test_fit_with_backgrounds_but_no_background_measurement(three_cameras):
    model = build_model("full")
    state = _standing(model)
    joints = model.joint_positions(state[None])[0]
    frames, bgs = _scene(model, state, three_cameras, TRUE_SCALE)
    cfg = TrackerConfig(model="full", particles=10, measurements=("edge",), shape="fit")
    tr = Tracker(cfg, three_cameras, joints, bgs)
    tr.step(frames)
    assert tr.shape_fit is not None and tr.background_pyramids is None


def test_torso_scale_widens_the_torso_only(three_cameras):
    """``torso_scale`` multiplies the torso's radii and nothing else: limbs, pose, joints kept."""
    model = build_model("full")
    state = _standing(model)
    joints = model.joint_positions(state[None])[0]

    def tracker(scale):
        cfg = TrackerConfig(model="full", particles=10, measurements=("edge",), torso_scale=scale)
        return Tracker(cfg, three_cameras, joints)

    plain, wide = tracker(1.0), tracker(1.3)
    g0 = plain.model.limb_geometry(plain.initial_state[None])
    g1 = wide.model.limb_geometry(wide.initial_state[None])
    trunk = [lb.kind == "torso" for lb in plain.model.limbs]  # with the spine, the chest too
    assert sum(trunk) == (2 if plain.model.has_spine else 1)
    expect = np.where(trunk, 1.3, 1.0)[:, None]
    np.testing.assert_allclose(g1.radii0, g0.radii0 * expect)
    np.testing.assert_allclose(g1.radii1, g0.radii1 * expect)
    np.testing.assert_allclose(g1.end, g0.end)
    np.testing.assert_allclose(wide.initial_state, plain.initial_state)
    from body_tracker.errors import InputError

    with pytest.raises((InputError, ValueError), match="torso_scale"):
        TrackerConfig(torso_scale=0.1).validate()
