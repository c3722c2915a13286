# SPDX-License-Identifier: BSD-3-Clause
"""The generator's stress suite (body_tracker/synth/stress.py).

Each option changes the images as stated.

Every rendered sequence here is seed 3, 2 frames, one background image, so a stressed
sequence can be compared pixel by pixel with the plain one: options that only restyle
keep the plain sequence's person, path, cameras and sensor noise.
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from body_tracker.body import JOINT_NAMES, build_model
from body_tracker.cli import build_parser, main, synth_stress
from body_tracker.joints import read_joints
from body_tracker.synth import Stress, parse_stress, plan_sequence, synthesize
from body_tracker.synth.person import _PARTS, _TEX, BUILD_GIRTH

pytestmark = pytest.mark.slow

SEED, FRAMES = 3, 2
CAMERAS = ["vr03_7", "vr05_7", "vr07_7"]
OCCLUDED = "vr05_7"
STEP = 1  # the light step's frame in the occluder sequence


def render(tmp_path_factory, name, stress=None, frames=FRAMES):
    return synthesize(
        tmp_path_factory.mktemp(name), frames=frames, seed=SEED, backgrounds=1, stress=stress
    )


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    return render(tmp_path_factory, "plain")


@pytest.fixture(scope="module")
def occluded(tmp_path_factory):
    """The stress suite's scene: a pole in one view, and the light halving at frame STEP."""
    return render(tmp_path_factory, "occluded", Stress(occluder=OCCLUDED, light_step=(STEP, 0.5)))


@pytest.fixture(scope="module")
def ramped(tmp_path_factory):
    return render(tmp_path_factory, "ramped", Stress(light_ramp=(0, 2, 0.6), colour_drift=0.2))


@pytest.fixture(scope="module")
def same(tmp_path_factory):
    return render(tmp_path_factory, "same", Stress(same_colour=frozenset({"legs", "arms"})))


@pytest.fixture(scope="module")
def room2(tmp_path_factory):
    return render(tmp_path_factory, "room2", Stress(room=2))


def frame(seq, cam, k):
    return cv2.imread(str(seq.root / f"moboJpg/04002/slowWalk/{cam}/im22_{k:08d}.jpg"))[
        ..., ::-1
    ].astype(float)


def frame_bytes(seq, cam, k):
    return (seq.root / f"moboJpg/04002/slowWalk/{cam}/im22_{k:08d}.jpg").read_bytes()


def background(seq, cam):
    return cv2.imread(
        str(seq.root / f"moboJpg/04002/bgImage/{cam}/backgroundImage22_00000000.jpg")
    )[..., ::-1].astype(float)


def silhouette(seq, cam, k):
    return (
        cv2.imread(
            str(seq.root / f"moboBgSub/04002/slowWalk/{cam}/sil1{k:04d}.pbm"), cv2.IMREAD_GRAYSCALE
        )
        > 127
    )


def dilate(mask, px):
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)) > 0


def erode(mask, px):
    return cv2.erode(mask.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)) > 0


def files(seq):
    return {
        p.relative_to(seq.root).as_posix(): p.read_bytes()
        for p in sorted(seq.root.rglob("*"))
        if p.is_file()
    }


def box_mask(cam, corners):
    """Pixels whose ray hits the box with these corners (index 4 ix + 2 iy + iz)."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    dirs = cam.backproject(np.stack([u, v], axis=-1).astype(float))
    centre = corners.mean(axis=0)
    axes = np.stack([corners[4] - corners[0], corners[2] - corners[0], corners[1] - corners[0]])
    half = np.linalg.norm(axes, axis=1) / 2
    axes = axes / (2 * half)[:, None]
    o = axes @ (cam.center - centre)
    d = dirs @ axes.T
    d = np.where(np.abs(d) < 1e-12, 1e-12, d)
    t1, t2 = (-half - o) / d, (half - o) / d
    near, far = np.minimum(t1, t2).max(axis=-1), np.maximum(t1, t2).min(axis=-1)
    return (near <= far) & (far > 0)


# -- the default ------------------------------------------------------------------------


def test_no_stress_is_the_plain_sequence(plain, tmp_path):
    again = synthesize(
        tmp_path / "again", frames=FRAMES, seed=SEED, backgrounds=1, stress=Stress()
    )
    assert files(again) == files(plain)
    assert parse_stress() == Stress() and Stress().describe() == ""
    assert synth_stress(build_parser().parse_args(["synth", "out"])) == Stress()


# -- light ------------------------------------------------------------------------------


def test_light_step_scales_the_whole_frame_from_its_frame_on(plain, occluded):
    others = [c for c in CAMERAS if c != OCCLUDED]
    for cam in CAMERAS:  # the background images keep the old exposure
        assert background(occluded, cam).tobytes() == background(plain, cam).tobytes()
    for cam in others:
        for k in range(STEP):  # before the step: the plain frames, byte for byte
            assert frame_bytes(occluded, cam, k) == frame_bytes(plain, cam, k)
        after, before = frame(occluded, cam, STEP), frame(occluded, cam, STEP - 1)
        away = ~dilate(silhouette(occluded, cam, STEP) | silhouette(occluded, cam, STEP - 1), 12)
        lit = away[..., None] & (before > 40) & (before < 250)
        assert abs(np.median(after[lit] / before[lit]) - 0.5) < 0.03, (
            cam
        )  # background pixels, frame to frame
        reference = frame(plain, cam, STEP)
        lit = (reference > 40) & (reference < 250)
        assert abs(np.median(after[lit] / reference[lit]) - 0.5) < 0.03, cam  # the person too


def test_light_ramp_and_colour_drift_follow_their_gains(plain, ramped):
    stress = ramped.stress
    for cam in CAMERAS:
        assert frame_bytes(ramped, cam, 0) == frame_bytes(plain, cam, 0)  # gain 1, no drift yet
        for k in range(1, FRAMES):
            gain, t = 1.0 - 0.4 * k / 2, k / (FRAMES - 1)  # gain 1 at frame 0 to 0.6 at frame 2
            want = gain * np.array([1 + 0.2 * t, 1.0, 1 - 0.2 * t])
            np.testing.assert_allclose(stress.exposure(k, FRAMES), want, rtol=1e-6)
            got, reference = frame(ramped, cam, k), frame(plain, cam, k)
            for c in range(3):
                lit = (reference[..., c] > 40) & (reference[..., c] < 250)
                ratio = np.median(got[..., c][lit] / reference[..., c][lit])
                assert abs(ratio - want[c]) < 0.03, (cam, k, c, ratio, want[c])


# -- occluder ---------------------------------------------------------------------------


def test_occluder_is_in_its_camera_frames_only_and_in_no_background(plain, occluded):
    calib = occluded.calibration.cameras
    corners = occluded.occluder
    assert corners is not None and plain.occluder is None
    cam = calib[OCCLUDED]
    pole = box_mask(cam, corners)
    assert 0.01 < pole.mean() < 0.5  # a pole across the view, not the whole image
    # it stands between the camera and the walk, clear of the walk
    foot = corners[::2, :2].mean(axis=0)
    walk = occluded.states[:, :2]
    assert (
        np.linalg.norm(foot - cam.center[:2]) < np.linalg.norm(walk - cam.center[:2], axis=1).max()
    )
    assert np.linalg.norm(walk - foot, axis=1).min() > 0.5
    bg = background(occluded, OCCLUDED)
    assert bg.tobytes() == background(plain, OCCLUDED).tobytes()
    for k in range(STEP):  # before the light step
        for other in CAMERAS:
            if other != OCCLUDED:
                assert frame_bytes(occluded, other, k) == frame_bytes(plain, other, k)
        img, sil = frame(occluded, OCCLUDED, k), silhouette(occluded, OCCLUDED, k)
        person = dilate(silhouette(plain, OCCLUDED, k), 12)
        on_pole = erode(pole, 3) & ~person  # the pole where the person is not
        assert on_pole.sum() > 500
        assert (
            np.abs(img - bg).mean(axis=2)[on_pole].mean() > 12.0
        )  # it is there, not in the background
        # nothing else changes (JPEG blocks touching the pole aside)
        np.testing.assert_array_equal(
            img[~dilate(pole, 24)], frame(plain, OCCLUDED, k)[~dilate(pole, 24)]
        )
        # the person's silhouette is what the pole leaves visible
        assert not (sil & ~silhouette(plain, OCCLUDED, k)).any()
        assert not (sil & erode(pole, 1)).any()


# -- clothing ---------------------------------------------------------------------------


def _mean_colour(img, pts):
    """Mean RGB of 5x5 patches around the pixels ``pts``."""
    return np.concatenate(
        [
            img[
                int(round(v)) - 2 : int(round(v)) + 3, int(round(u)) - 2 : int(round(u)) + 3
            ].reshape(-1, 3)
            for u, v in pts
        ]
    ).mean(axis=0)


def same_colour(a, b) -> bool:
    """Whether RGB means ``a`` and ``b`` are one colour under different shading.

    Within JPEG and noise.
    """
    b = b * a.sum() / b.sum()
    return bool(np.abs(a - b).max() < max(4.0, 0.06 * a.mean()))


def test_same_colour_clothing_has_one_colour_over_each_limb(plain, same):
    # the plan is the plain one, only the textures change
    np.testing.assert_array_equal(same.states, plain.states)
    np.testing.assert_array_equal(same.countertop, plain.countertop)
    a0 = plan_sequence(frames=FRAMES, seed=SEED).person.atlas
    a1 = plan_sequence(frames=FRAMES, seed=SEED, stress=same.stress).person.atlas

    def block(atlas, part):
        i = _PARTS.index(part)
        return atlas[i * _TEX : (i + 1) * _TEX]

    for side in ("right", "left"):
        legs = [block(a1, f"{side}_{p}") for p in ("thigh", "knee", "calf")]
        arms = [block(a1, f"{side}_{p}") for p in ("shoulder", "upper_arm", "elbow", "forearm")]
        for group in (legs, arms):
            for b in group[1:]:
                np.testing.assert_array_equal(b, group[0])  # one fabric, no seam, cuff or hem
        assert not np.array_equal(block(a0, f"{side}_forearm"), block(a0, f"{side}_upper_arm"))
        np.testing.assert_array_equal(block(a1, f"{side}_hand"), block(a0, f"{side}_hand"))
    for part in ("torso", "head", "right_foot", "neck"):
        np.testing.assert_array_equal(block(a1, part), block(a0, part))
    # in the images: the near limb's upper and lower segment share their colour, unlike
    # the plain sequence's short sleeves
    geom = build_model("full", same.shape, spine=False).limb_geometry(same.states)
    names = build_model("full", same.shape, spine=False).limb_names
    for cam in same.calibration.cameras.values():
        side = min(
            ("right", "left"),
            key=lambda s: np.linalg.norm(
                geom.start[1, names.index(f"{s}_upper_arm")] - cam.center
            ),
        )
        for seq in (same, plain):
            img = frame(seq, cam.name, 1)
            for upper, lower in (("thigh", "calf"), ("upper_arm", "forearm")):
                colours = []
                for limb in (upper, lower):
                    i = names.index(f"{side}_{limb}")
                    pts = [
                        geom.start[1, i] + f * (geom.end[1, i] - geom.start[1, i])
                        for f in np.linspace(0.3, 0.7, 5)
                    ]
                    colours.append(_mean_colour(img, cam.project(np.array(pts))))
                if seq is same or upper == "thigh":  # plain trousers are one colour too
                    assert same_colour(*colours), (cam.name, seq is same, upper, colours)
                else:
                    assert not same_colour(*colours), (cam.name, upper, colours)


# -- body shape -------------------------------------------------------------------------


def test_stature_scales_the_ground_truth():
    short, tall = (
        plan_sequence(frames=10, seed=SEED, stress=Stress(stature=h)) for h in (1.55, 1.95)
    )
    head = JOINT_NAMES.index("head")
    assert short.shape.stature == 1.55 and tall.shape.stature == 1.95
    ratio = tall.joints[:, head, 2].mean() / short.joints[:, head, 2].mean()
    assert abs(ratio - 1.95 / 1.55) < 0.02 * 1.95 / 1.55
    for p, h in ((short, 1.55), (tall, 1.95)):
        assert 0.95 * h < p.joints[:, head, 2].max() <= h


def test_build_and_elliptical_torso_change_the_girths():
    plans = {
        b: plan_sequence(frames=2, seed=SEED, stress=Stress(build=b)) for b in ("slim", "heavy")
    }
    plain = plan_sequence(frames=2, seed=SEED)
    for kind in ("torso", "pelvis", "right_thigh", "left_upper_arm", "right_calf", "head"):
        k = kind.split("_", 1)[1] if "_" in kind else kind
        slim, heavy = (plans[b].shape.segments[kind] for b in ("slim", "heavy"))
        assert slim[0] == heavy[0] == plain.shape.segments[kind][0]  # lengths: the drawn ones
        np.testing.assert_allclose(
            heavy[1] / slim[1], BUILD_GIRTH["heavy"][k] / BUILD_GIRTH["slim"][k]
        )
    # outside the drawn overall build 0.92-1.12 (the plain plan drew one in that range)
    torso = plain.shape.segments["torso"][1]
    assert (plans["slim"].shape.segments["torso"][1] <= 0.80 / 0.92 * torso + 1e-12).all()
    assert (plans["heavy"].shape.segments["torso"][1] >= 1.30 / 1.12 * torso - 1e-12).all()
    flat = plan_sequence(frames=2, seed=SEED, stress=Stress(elliptical_torso=True))
    for trunk in ("torso", "pelvis"):
        for end in (1, 2):
            r, r0 = flat.shape.segments[trunk][end], plain.shape.segments[trunk][end]
            assert abs(r[0] / r[1] - 0.5) < 1e-9 and abs(r[0] * r[1] - r0[0] * r0[1]) < 1e-12
    for p in (*plans.values(), flat):  # the arms clear the trunk
        top = p.shape.segments["torso"][2][1]
        assert abs(p.shape.offsets["left_shoulder"][1]) >= top + 0.012 * p.shape.stature - 1e-12


def test_other_body_shape_ground_truth_is_the_rendered_body(tmp_path_factory):
    seq = render(
        tmp_path_factory,
        "shape",
        Stress(stature=1.92, build="heavy", elliptical_torso=True),
        frames=1,
    )
    truth = read_joints(seq.truth_path)
    model = build_model("full", seq.shape, spine=False)
    np.testing.assert_allclose(truth.positions, model.joint_positions(seq.states), atol=2e-6)
    inner = [JOINT_NAMES.index(n) for n in JOINT_NAMES if n != "head"]
    for cam in seq.calibration.cameras.values():
        uv = np.rint(cam.project(seq.joints[0, inner])).astype(int)
        assert silhouette(seq, cam.name, 0)[uv[:, 1], uv[:, 0]].sum() >= len(inner) - 1, cam.name


# -- second room ------------------------------------------------------------------------


def test_second_room_changes_textures_colours_and_light_only(plain, room2):
    p0, p2 = (
        plan_sequence(frames=FRAMES, seed=SEED),
        plan_sequence(frames=FRAMES, seed=SEED, stress=room2.stress),
    )
    assert p2.person.light.ambient < 0.45 <= p0.person.light.ambient  # harder light
    assert not np.allclose(p2.person.light.colour, p0.person.light.colour)
    np.testing.assert_array_equal(room2.states, plain.states)
    assert room2.calibration_path.read_bytes() == plain.calibration_path.read_bytes()
    for cam in CAMERAS:
        for k in range(FRAMES):  # same person, same geometry
            assert np.array_equal(silhouette(room2, cam, k), silhouette(plain, cam, k))
        b0, b2 = background(plain, cam), background(room2, cam)
        assert np.abs(b0 - b2).mean() > 15.0, cam
        # walls and floor of other texture: the background's fine detail differs
        g0, g2 = (cv2.cvtColor(b.astype(np.uint8), cv2.COLOR_RGB2GRAY) for b in (b0, b2))
        assert (
            np.abs(cv2.Laplacian(g0, cv2.CV_64F) - cv2.Laplacian(g2, cv2.CV_64F)).mean() > 2.0
        ), cam


# -- the command line -------------------------------------------------------------------


def test_cli_options_make_the_stress():
    args = build_parser().parse_args(
        [
            "synth",
            "out",
            "--light-step",
            "30:0.5",
            "--light-ramp",
            "5:40:1.5",
            "--colour-drift",
            "-0.1",
            "--occluder",
            "vr03_7",
            "--same-colour",
            "legs,arms",
            "--stature",
            "1.6",
            "--build",
            "slim",
            "--elliptical-torso",
            "--room",
            "2",
        ]
    )
    stress = synth_stress(args)
    assert stress == Stress(
        light_step=(30, 0.5),
        light_ramp=(5, 40, 1.5),
        colour_drift=-0.1,
        occluder="vr03_7",
        same_colour=frozenset({"legs", "arms"}),
        stature=1.6,
        build="slim",
        elliptical_torso=True,
        room=2,
    )
    assert (
        synth_stress(build_parser().parse_args(["synth", "out", *stress.describe().split()]))
        == stress
    )


def test_cli_renders_a_stressed_sequence(tmp_path, capsys):
    out = tmp_path / "seq"
    assert main(["synth", str(out), "--frames", "1", "--same-colour", "legs", "--room", "2"]) == 0
    said = capsys.readouterr().out
    assert "stress: --same-colour legs --room 2" in said
    assert len(list(Path(out).rglob("*.jpg"))) == 3 + 3 * 3


@pytest.mark.parametrize(
    "option, value, needle",
    [
        ("--light-step", "5", "FRAME:GAIN"),
        ("--light-step", "a:0.5", "'a'"),
        ("--light-step", "3:0", "gain"),
        ("--light-step", "60:0.5", "frame 60"),
        ("--light-ramp", "5:3:0.5", "START < END"),
        ("--light-ramp", "1:2", "START:END:GAIN"),
        ("--colour-drift", "x", "'x'"),
        ("--colour-drift", "0.9", "0.9"),
        ("--occluder", "vr99", "vr99"),
        ("--same-colour", "legs,feet", "feet"),
        ("--same-colour", ",", "subset"),
        ("--stature", "3", "3.0 m"),
        ("--stature", "nan", "nan"),
        ("--build", "fat", "fat"),
        ("--room", "3", "3"),
        ("--room", "two", "two"),
    ],
)
def test_bad_stress_options_end_with_one_line(tmp_path, capsys, option, value, needle):
    out = tmp_path / "seq"
    assert main(["synth", str(out), option, value]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and option in lines[0] and needle in lines[0], lines
    assert not out.exists()  # refused before anything is written


def test_missing_stress_value_ends_with_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["synth", "out", "--light-step"])
    assert e.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--light-step" in lines[0], lines


def test_stress_streams_are_independent_of_the_plan():
    """Each option draws from its own stream: combining options changes none of their draws."""
    s = Stress()
    draws = [s.rng(SEED, o).uniform() for o in ("same_colour", "room", "occluder")]
    assert len(set(draws)) == 3
    plan_rng = np.random.default_rng(np.random.SeedSequence(SEED).spawn(2)[0])
    assert plan_rng.uniform() not in draws
    a = plan_sequence(
        frames=2,
        seed=SEED,
        stress=Stress(room=2, same_colour=frozenset({"arms"}), occluder="vr03_7"),
    )
    b = plan_sequence(frames=2, seed=SEED, stress=Stress(room=2))
    c = plan_sequence(frames=2, seed=SEED, stress=Stress(occluder="vr03_7"))
    for field in ("direction", "colour", "ambient", "diffuse"):
        np.testing.assert_array_equal(
            getattr(a.person.light, field), getattr(b.person.light, field)
        )
    np.testing.assert_array_equal(a.scene.occluder.corners(), c.scene.occluder.corners())
    np.testing.assert_array_equal(a.states, b.states)
