# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the body shape fitted to the silhouettes of real footage.

Body shape from the silhouettes on real footage (../shared/data/pose2sim_balancing):
the limb radii fitted at the first frame against a background estimated with the person
at the first pose masked out (the peer's first row only).  Skips cleanly where ../shared
is absent.
"""

from capture import footage, import_capture
import numpy as np
import pytest

from body_tracker.background import FOREGROUND_THRESHOLD, write_backgrounds
from body_tracker.calibration import load_calibration
from body_tracker.fitting import fit_body
from body_tracker.joints import read_joints, write_joints
from body_tracker.mobo import MoboSequence
from body_tracker.shape import LIMITS, fit_shape, foreground, scan_ratios, with_radius_scale

pytestmark = [footage, pytest.mark.slow]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("capture")
    s = import_capture(out / "seq")
    first = read_joints(s.joints_path)
    init = out / "init.csv"
    write_joints(init, [0], first.positions[:1])
    write_backgrounds(s.root, s.subject, s.walk, s.cameras, s.calibration_path, init)
    return s, first.positions[0]


def test_fitted_widths_match_the_silhouettes(capture):
    """The fitted limb widths match the silhouettes, where the unfitted ones did not.

    Bounds: after the fit, each limb's (left and right pooled) silhouette / model width,
    the median over views of each view's median, within 0.8-1.25 where six scan lines
    count and the fit did not stop at its limits (measured 0.97-1.13: thighs 1.13, calves,
    head, forearms and soles 0.97-1.03; the upper arms, whose silhouettes merge with the
    torso's, give 3 lines and are left as they are); before it, the head and calves at
    least 15 % narrower than the person (measured 1.69 and 1.32).  The silhouettes are
    the fit's own: the foreground at the default threshold.
    """
    s, joints = capture
    cams = load_calibration(s.calibration_path).select(s.cameras)
    seq = MoboSequence(s.root, s.subject, s.walk, s.cameras)
    images, bgs = seq.frame(0), [seq.background(c) for c in s.cameras]
    model, state = fit_body("full", joints, limits="anatomical")
    fit = fit_shape(model, state, cams, images, bgs)
    fitted = with_radius_scale(model, fit.scale, limits="anatomical")
    # the silhouettes by the fit's own rule (its default threshold)
    masks = [foreground(i, b, FOREGROUND_THRESHOLD) for i, b in zip(images, bgs)]

    names = model.limb_names

    def ratios(m):
        """Return each limb pair's silhouette / model width ratio and its number of scan lines.

        Per limb pair (left and right pooled, as the fit pools them): the median over
        views of each view's median ratio, and the scan lines.
        """
        per = [scan_ratios(m, state, cam, mask) for cam, mask in zip(cams, masks)]
        out = {}
        for name in names:
            pair = [names.index(n) for n in (name, name.replace("right_", "left_")) if n in names]
            views = [np.median(p[li]) for p in per for li in pair if p[li].size >= 2]
            out[name.replace("right_", "")] = (
                np.median(views) if views else np.nan,
                sum(p[li].size for p in per for li in pair),
            )
        return out

    before, after = ratios(model), ratios(fitted)
    checked = 0
    for part, (r, lines) in after.items():
        if part.startswith("left_"):
            continue
        clipped = any(
            abs(fit.scale[li] - b) < 1e-9
            for li, n in enumerate(names)
            if n.endswith(part)
            for b in LIMITS
        )
        if lines >= 6 and not clipped:
            assert 0.8 < r < 1.25, (part, r, lines, fit.describe())
            checked += 1
    assert checked >= 4
    for part in ("head", "calf"):
        assert before[part][0] > 1.15, (part, before[part])
