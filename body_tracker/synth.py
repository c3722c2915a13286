"""Synthetic CMU-MoBo-style sequences: the project's embedded default data.

:func:`synthesize` writes a complete MoBo directory (../shared/spec/formats.md §1), a Tsai
calibration file (§2) and the ground-truth joints (§3) of a person walking through a
cluttered room seen by three calibrated cameras.  Everything follows from ``seed``
(numpy Generators only), so the same seed gives byte-identical files.

What is drawn from the seed, and why
------------------------------------
*Person.*  Stature 1.55-1.95 m with a few per cent of variation in segment lengths,
girths and shoulder/hip breadth around :meth:`BodyShape.from_stature`.  The rendered
body is the ``full`` model's tapered elliptical cylinders plus geometry no tracker
model has - ellipsoid feet, hands and knee/elbow/shoulder caps, a neck - so the
images are never an exact instance of the model.  Clothing is
a short-sleeved shirt (stripes, plaid or a chest print), trousers with side seams, a
belt, shoes, skin and hair with a simple face; every texture is painted in the
surface's own (along, around) coordinates, so it moves with the limb (the trackers
match templates against the first frame).  Shading is Lambertian from one fixed
directional light plus a hemispherical ambient term, and the body casts a soft
shadow on the floor, as real people do for background subtraction.  The head is the
model's cylinder from a fifth of its length up, its crown rounded off inside it (the
ground-truth head point is the crown's apex), above a narrower neck.

*Gait.*  A foot-placement walking generator rather than free joint-angle curves:
feet are planted on the floor, roll from heel to toe on their ellipsoid soles
without slipping, and swing to the next footstep; the pelvis follows the path at the
drawn speed (0.9-1.4 m/s) with a vertical bob at twice the stride frequency, a lateral
sway towards the stance leg, a small surge and pelvic yaw, roll and forward lean.
Hip flexion, abduction and knee flexion are then solved by inverse kinematics on
the model itself, so the feet never slide or enter the floor and the angles come
out as in real walking (typically hip -12..+35 deg, knee 5..57 deg, pelvis bob 3-4 cm,
cadence 90-120 steps/min).  The pelvis height is the highest that keeps every knee
flexed by a few degrees.  Arms swing against the legs, elbows flex 10-35 deg,
shoulders are abducted a few degrees so the arms clear the torso, the head nods
slightly.  The hip abduction/rotation and shoulder abduction are exactly what the
16-DOF walking model cannot represent.

*Path and cameras.*  A slightly curved path (curvature up to 0.06 1/m); walks longer
than 3.2 m (over about 80 frames) go round a circle of radius 1.3-1.5 m instead, so
the person stays in view.  Three Tsai cameras placed like MoBo's: roughly side-on,
front-diagonal, and a high rear-diagonal one that sees the motion mostly along its
optical axis (the thesis's camera 3), 4.2-6.8 m from the walk (6.5-7.5 m round a
circle), 0.8-2.5 m high, with focal length 6-12 mm chosen so the person is about
255-295 px tall at mid distance, kappa1 of either sign giving 3-15 px of distortion
at the image corners, the principal point up to 10 px off centre, sx within 0.6 %
of 1 and a small roll.  If any rendered vertex of any frame would come within 10 px
of an image border, or the person's height leaves 190-370 px, path and cameras are
re-drawn (deterministically, from the same stream).

*Scene.*  A room (tiled or planked floor, four walls with baseboards, ceiling)
with posters, a whiteboard, a door, windows, bookshelves and wall shelves, a
countertop with long straight high-contrast edges (the thesis's Figure 2.12) placed
beyond the path as seen from the side camera, and floor clutter placed beyond the
walk as some camera sees it.  An object is re-drawn if it would stand within 0.6 m of
the walk (0.4 m for furniture against a wall), within 1.2 m of a camera, on another
object, or across any camera's line of sight to the person's surface (sampled, with
3 cm to spare) or to the countertop's top.

Image formation
---------------
The static scene is ray-cast once per camera; the person is triangulated
(20 segments around, 10 along, capped) and rasterised with a per-pixel z-buffer,
both into a pinhole canvas with the camera's own intrinsic matrix, 2x supersampled
and box-filtered.  The Tsai distortion is then applied exactly by ``cv2.remap``: every
output pixel is back-projected in closed form (:meth:`TsaiCamera.pixels_to_normalized`)
onto the canvas, so an image point is exactly where :meth:`TsaiCamera.project` puts it.
Last come a slight optical blur, vignetting, a per-camera colour balance,
per-frame gain flicker, Gaussian sensor noise and JPEG compression.  Background
images are the same scene render with fresh noise each; silhouettes are the
distorted person coverage thresholded at one half (the shadow is not part of them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from .body import JOINT_NAMES, BodyModel, BodyShape, build_model
from .calibration import Calibration, save_calibration
from .camera import TsaiCamera, angles_zyx, look_at
from .joints import write_joints
from .mobo import background_path, frame_path, silhouette_path

PIXEL_MM = 0.0098  # Tsai dx = dy = dpx = dpy: a 640-element, 6.3 mm wide sensor
SUPERSAMPLE = 2
VIEW_MARGIN = 10.0  # pixels between the person and every image border
HEIGHT_PX = (190.0, 370.0)  # allowed projected person heights
_ATTEMPTS = 200

# Feet, as fractions of stature: ellipsoid semi-axes (height, width, length), the
# centre's forward offset from the ankle, and the ankle's height above the sole.
_FOOT_SEMI = np.array([0.024, 0.030, 0.075])
_FOOT_FORWARD = 0.035
_FOOT_DROP = 0.040

_AROUND, _ALONG = 20, 10  # cylinder tessellation
_LON, _LAT = 16, 10  # ellipsoid tessellation
_TEX = 128  # texture size per body part (along x around)


@dataclass
class SynthResult:
    """What :func:`synthesize` wrote, and the truth behind it."""

    root: Path
    subject: str
    walk: str
    cameras: list
    frames: int
    fps: float
    seed: int
    calibration_path: Path
    truth_path: Path
    stature: float  # metres, sole to the top of the head standing upright
    shape: BodyShape  # build_model("full", shape) reproduces the rendered limbs and joints
    speed: float  # mean walking speed, m/s
    cadence: float  # steps per minute
    states: np.ndarray  # (frames, 24) ``full`` model states that were rendered
    joints: np.ndarray  # (frames, 15, 3) ground truth, as in truth_path
    calibration: Calibration
    countertop: np.ndarray  # (8, 3) corners of the countertop box, index = 4ix + 2iy + iz
    person_height_px: dict  # camera -> median projected height of the person


@dataclass
class SequencePlan:
    """Everything :func:`synthesize` renders, drawn from the seed but not yet imaged."""

    seed: int
    fps: float
    width: int
    height: int
    shape: BodyShape
    model: BodyModel
    states: np.ndarray
    feet: tuple  # (centres (F, 2, 3), unit axes (F, 2, 3, 3)) of the right and left foot
    calibration: Calibration
    speed: float
    cadence: float
    person: "_Person"
    scene: "_Scene"

    @property
    def joints(self) -> np.ndarray:
        return self.model.joint_positions(self.states)


# ----------------------------------------------------------------------------------
# public entry points

def synthesize(out_dir, frames: int = 60, seed: int = 1, subject: str = "04002", walk: str = "slowWalk",
               cameras=("vr03_7", "vr05_7", "vr07_7"), width: int = 640, height: int = 486, fps: float = 30.0,
               backgrounds: int = 3, silhouettes: bool = True, jpeg_quality: int = 90) -> SynthResult:
    """Render a synthetic MoBo sequence into ``out_dir`` (see the module docstring)."""
    if backgrounds < 1:
        raise ValueError("backgrounds must be at least 1")
    root = Path(out_dir)
    plan = plan_sequence(frames=frames, seed=seed, cameras=cameras, width=width, height=height, fps=fps)
    sensor_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    views = [_View(cam, plan.scene, plan.person.light, sensor_rng) for cam in plan.calibration.cameras.values()]

    for view in views:
        for k in range(backgrounds):
            path = background_path(root, subject, view.cam.name, k)
            _write_jpeg(path, view.expose(view.static, sensor_rng), jpeg_quality)

    heights = {v.cam.name: [] for v in views}
    centres, axes = plan.feet
    for k in range(frames):
        surface = _person_surface(plan.person, plan.states[k:k + 1], centres[k:k + 1], axes[k:k + 1])
        for view in views:
            image, mask = view.render(surface, plan.person)
            _write_jpeg(frame_path(root, subject, walk, view.cam.name, k), view.expose(image, sensor_rng),
                        jpeg_quality)
            if silhouettes:
                _write_pbm(silhouette_path(root, subject, walk, view.cam.name, k), mask)
            rows = np.nonzero(mask.any(axis=1))[0]
            heights[view.cam.name].append(rows[-1] - rows[0] + 1 if rows.size else 0)

    calibration_path = root / "calibration.yaml"
    save_calibration(calibration_path, plan.calibration)
    truth_path = root / "ground_truth.csv"
    joints = plan.joints
    write_joints(truth_path, range(frames), joints)
    return SynthResult(
        root=root, subject=subject, walk=walk, cameras=list(plan.calibration.cameras), frames=frames,
        fps=fps, seed=seed, calibration_path=calibration_path, truth_path=truth_path,
        stature=plan.shape.stature, shape=plan.shape, speed=plan.speed, cadence=plan.cadence, states=plan.states,
        joints=joints, calibration=plan.calibration, countertop=plan.scene.countertop.corners(),
        person_height_px={name: float(np.median(h)) for name, h in heights.items()},
    )


def plan_sequence(frames: int = 60, seed: int = 1, cameras=("vr03_7", "vr05_7", "vr07_7"),
                  width: int = 640, height: int = 486, fps: float = 30.0) -> SequencePlan:
    """Draw the person, gait, path, cameras and scene of a sequence without rendering it.

    Deterministic in its arguments; :func:`synthesize` renders exactly this plan.
    """
    names = list(cameras)
    if frames < 1:
        raise ValueError("frames must be at least 1")
    if not names or len(set(names)) != len(names):
        raise ValueError(f"cameras must be distinct names, not {names}")
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    person = _draw_person(rng)
    gait = _draw_gait(rng, person.shape.stature)
    times = np.arange(frames) / float(fps)
    z0 = _pelvis_height(gait, person)
    for _ in range(_ATTEMPTS):
        path = _draw_path(rng, gait.speed * max(times[-1], 1.0 / fps))
        states, feet = _walk(gait, person, path, times, z0)
        cams = _draw_cameras(rng, names, path, states[:, :2], person.shape.stature, width, height)
        if _fits(cams, person, states, feet, width, height):
            break
    else:
        raise RuntimeError(f"seed {seed}: no camera placement keeps the person in view")
    scene = _draw_scene(rng, cams, person, states, feet, path)
    calibration = Calibration(world_frame="world", cameras={c.name: c for c in cams})
    return SequencePlan(seed=seed, fps=float(fps), width=width, height=height, shape=person.shape,
                        model=person.model, states=states, feet=feet, calibration=calibration,
                        speed=gait.speed, cadence=gait.cadence, person=person, scene=scene)


# ----------------------------------------------------------------------------------
# the person: shape, clothing, surface

@dataclass
class _Person:
    shape: BodyShape
    model: BodyModel
    atlas: np.ndarray  # (parts * _TEX, _TEX, 3) textures, one block of rows per part
    light: "_Light"

    @property
    def stature(self) -> float:
        return self.shape.stature


@dataclass
class _Light:
    direction: np.ndarray  # unit vector towards the light
    colour: np.ndarray
    ambient: float
    diffuse: float

    def shade(self, normals: np.ndarray) -> np.ndarray:
        """Lambertian intensity (..., 3) of unit normals (..., 3), hemispherical ambient."""
        lam = np.maximum(normals @ self.direction, 0.0)
        level = self.ambient * (0.8 + 0.2 * normals[..., 2]) + self.diffuse * lam
        return level[..., None] * self.colour


def _draw_shape(rng) -> BodyShape:
    """Average proportions varied by a few per cent, rescaled to the drawn stature."""
    stature = rng.uniform(1.55, 1.95)
    base = BodyShape.from_stature(stature)
    kinds = ("thigh", "calf", "upper_arm", "forearm", "torso", "head", "pelvis")
    length = {k: rng.normal(1.0, 0.03) for k in kinds}
    girth = {k: rng.normal(1.0, 0.06) for k in kinds}
    build = rng.uniform(0.92, 1.12)
    breadth = rng.normal(1.0, 0.04)
    drop = _FOOT_DROP * stature
    upright = sum(base.segments[n][0] * length[k] for n, k in
                  (("right_thigh", "thigh"), ("right_calf", "calf"), ("torso", "torso"), ("head", "head")))
    scale = (stature - drop) / upright
    segments = {}
    for name, (ln, r0, r1) in base.segments.items():
        kind = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
        g = girth[kind] * build
        segments[name] = (ln * length[kind] * scale, r0 * g, r1 * g)
    offsets = {}
    for name, off in base.offsets.items():
        off = off * np.array([1.0, breadth, length["torso"] * scale])
        offsets[name] = off
    return BodyShape(stature=stature, segments=segments, offsets=offsets)


def _draw_person(rng) -> _Person:
    shape = _draw_shape(rng)
    model = build_model("full", shape)
    elevation = rng.uniform(np.radians(50), np.radians(70))
    azimuth = rng.uniform(0, 2 * np.pi)
    light = _Light(direction=np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                       np.sin(elevation)]),
                   colour=np.array([1.0, rng.uniform(0.95, 0.99), rng.uniform(0.88, 0.95)]),
                   ambient=rng.uniform(0.55, 0.65), diffuse=rng.uniform(0.38, 0.48))
    clothes = _draw_clothes(rng)
    tex = []
    for name, length, girth in _part_dimensions(model, shape):
        tex.append(_part_texture(rng, name, clothes, length, girth))
    return _Person(shape=shape, model=model, atlas=np.concatenate(tex, axis=0).astype(np.float32), light=light)


_PARTS = ("right_thigh", "right_calf", "left_thigh", "left_calf", "torso", "head",
          "right_upper_arm", "right_forearm", "left_upper_arm", "left_forearm",
          "neck", "right_hand", "left_hand", "right_foot", "left_foot",
          "right_knee", "left_knee", "right_elbow", "left_elbow", "right_shoulder", "left_shoulder")
_HEAD_FROM = 0.22  # the head is drawn from here along its axis; a narrower neck below
_NECK = (0.3, 0.65)  # neck length (fraction of head length) and radius (fraction of head radius)
_CROWN = 0.3  # fraction of the head's length rounded off at the top


def _ellipse_perimeter(a, b) -> float:
    return float(np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b))))


def _joint_caps(shape: BodyShape):
    """Semi-axes (cross1, cross2, along) of the knee, elbow and shoulder ellipsoids."""
    seg = shape.segments
    caps = {}
    for side in ("right", "left"):
        for name, upper, lower in (("knee", "thigh", "calf"), ("elbow", "upper_arm", "forearm")):
            r = np.maximum(seg[f"{side}_{upper}"][2], seg[f"{side}_{lower}"][1])
            caps[f"{side}_{name}"] = np.array([r[0], r[1], 0.9 * r.mean()])
        r = seg[f"{side}_upper_arm"][1]
        caps[f"{side}_shoulder"] = np.array([1.3 * r[0], 1.3 * r[1], 1.2 * r.mean()])
    return caps


def _hand_semi(stature: float) -> np.ndarray:
    return np.array([0.024, 0.010, 0.052]) * stature


def _part_dimensions(model: BodyModel, shape: BodyShape):
    """(part, length along its texture's v, girth around its u) in metres, in _PARTS order."""
    caps = _joint_caps(shape)
    h = shape.stature
    out = []
    for name in _PARTS:
        if name in model.limb_names:
            length, r0, r1 = shape.segments[name]
            r = (r0 + r1) / 2
            out.append((name, length, _ellipse_perimeter(*r)))
        elif name == "neck":
            length, r0, _ = shape.segments["head"]
            out.append((name, _NECK[0] * length, _ellipse_perimeter(*(_NECK[1] * r0))))
        else:
            semi = {"hand": _hand_semi(h), "foot": _FOOT_SEMI * h}.get(name.split("_", 1)[1])
            semi = caps[name] if semi is None else semi
            out.append((name, 2 * semi[2], _ellipse_perimeter(semi[0], semi[1])))
    return out


# -- clothing ------------------------------------------------------------------------

def _hsv(h, s, v) -> np.ndarray:
    px = np.uint8([[[int(h * 179) % 180, int(s * 255), int(v * 255)]]])
    return cv2.cvtColor(px, cv2.COLOR_HSV2RGB)[0, 0] / 255.0


def _draw_clothes(rng) -> dict:
    """Colours and patterns of one person's clothes, skin, hair and shoes."""
    hue = rng.uniform()
    shirt = _hsv(hue, rng.uniform(0.25, 0.75), rng.uniform(0.35, 0.85))
    second = _hsv((hue + rng.uniform(0.3, 0.7)) % 1.0, rng.uniform(0.2, 0.8), rng.uniform(0.15, 0.95))
    trousers = [(0.20, 0.26, 0.42), (0.55, 0.48, 0.35), (0.09, 0.09, 0.10), (0.35, 0.35, 0.37),
                (0.30, 0.32, 0.20), (0.10, 0.12, 0.25)]
    skins = np.array([(0.87, 0.70, 0.60), (0.35, 0.23, 0.17)])
    hairs = [(0.05, 0.04, 0.04), (0.18, 0.11, 0.07), (0.35, 0.22, 0.12), (0.70, 0.58, 0.36), (0.55, 0.55, 0.55)]
    shoes = [(0.06, 0.06, 0.06), (0.25, 0.15, 0.08), (0.85, 0.85, 0.83), (0.40, 0.40, 0.42), (0.15, 0.20, 0.45)]

    def jitter(colour):
        return np.clip(np.asarray(colour) * rng.uniform(0.88, 1.12, 3), 0, 1)

    s = rng.uniform()
    return {
        "shirt": shirt, "shirt2": second,
        "pattern": ("stripes", "plaid", "print")[rng.integers(3)],
        "period": rng.uniform(0.03, 0.08), "duty": rng.uniform(0.3, 0.6),
        "trousers": jitter(trousers[rng.integers(len(trousers))]),
        "skin": jitter(skins[0] * (1 - s) + skins[1] * s),
        "hair": jitter(hairs[rng.integers(len(hairs))]),
        "shoes": jitter(shoes[rng.integers(len(shoes))]),
        "sole": jitter((0.8, 0.78, 0.72) if rng.uniform() < 0.5 else (0.12, 0.11, 0.1)),
        "belt": jitter((0.12, 0.08, 0.05)),
        "hem": rng.uniform(0.45, 0.85),
        "belt_at": rng.uniform(0.22, 0.30),
    }


def _periodic_noise(rng, h: int, w: int, sigma: float) -> np.ndarray:
    """Unit-variance Gaussian-smoothed noise (h, w), periodic in both directions."""
    n = rng.standard_normal((h, w)).astype(np.float32)
    pad = int(np.ceil(3 * sigma)) + 1
    big = np.pad(n, pad, mode="wrap")
    big = cv2.GaussianBlur(big, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    out = big[pad:pad + h, pad:pad + w]
    return (out - out.mean()) / (out.std() + 1e-9)


def _part_texture(rng, name: str, clothes: dict, length: float, girth: float) -> np.ndarray:
    """Texture (_TEX along x _TEX around, RGB) of one body part.

    Rows run along the part (v = 0 at its joint end), columns around it (u = 0 along
    its first cross-section axis: the body's front for limbs and head, the sole for
    feet).  Patterns are laid out in metres so stripes have one period everywhere.
    """
    v = (np.arange(_TEX) / (_TEX - 1))[:, None]
    u = ((np.arange(_TEX) + 0.5) / _TEX)[None, :]
    along, theta = v * length, 2 * np.pi * u
    fine, coarse = _periodic_noise(rng, _TEX, _TEX, 0.8), _periodic_noise(rng, _TEX, _TEX, 5.0)
    kind = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
    ones = np.ones((_TEX, _TEX, 1))

    def fabric(colour, amount=0.06):
        return colour * ones * (1 + amount * fine[..., None] + amount * coarse[..., None])

    def shirt():
        c1, c2 = clothes["shirt"], clothes["shirt2"]
        period, duty = clothes["period"], clothes["duty"]
        rings = (along / period) % 1.0 < duty
        if clothes["pattern"] == "stripes":
            col = np.where(rings[..., None], c2, c1) * ones
        elif clothes["pattern"] == "plaid":
            columns = max(1, int(round(girth / period)))
            lines = (u * columns) % 1.0 < duty
            mix = 0.5 * rings[..., None] + 0.5 * lines[..., None]
            col = c1 * (1 - mix) + c2 * mix
        else:
            col = c1 * ones
            if kind == "torso":
                col = _chest_print(rng, col, theta, v, c2)
        return col * (1 + 0.05 * fine[..., None] + 0.04 * coarse[..., None])

    def trousers():
        col = fabric(clothes["trousers"], 0.07)
        around = np.minimum(np.abs(theta - np.pi / 2), np.abs(theta - 3 * np.pi / 2)) * girth / (2 * np.pi)
        return np.where((around < 0.004)[..., None], col * 0.7, col)

    skin = fabric(clothes["skin"], 0.03)
    if kind in ("thigh", "knee"):
        return trousers()
    if kind == "calf":
        col = trousers()
        return np.where((v > 0.96)[..., None], col * 0.8, col)
    if kind in ("forearm", "elbow", "neck"):
        return skin
    if kind == "hand":
        return skin * np.array([0.95, 0.9, 0.88])
    if kind == "shoulder":
        return shirt()
    if kind == "upper_arm":
        hem = clothes["hem"]
        col = np.where((v < hem)[..., None], shirt(), skin)
        return np.where(((v > hem - 0.04) & (v < hem))[..., None], col * 0.8, col)
    if kind == "torso":
        lo = clothes["belt_at"]
        hi = lo + 0.035 / length
        buckle = np.broadcast_to(np.cos(theta) > 0.994, (_TEX, _TEX))
        belt = np.where(buckle[..., None], np.array([0.75, 0.70, 0.55]), fabric(clothes["belt"], 0.05))
        return np.where((v < lo)[..., None], trousers(), np.where((v < hi)[..., None], belt, shirt()))
    if kind == "foot":
        col = fabric(clothes["shoes"], 0.05)
        col = np.where((np.cos(theta) > 0.72)[..., None], clothes["sole"], col)
        laces = (np.cos(theta) < -0.8) & (v > 0.45) & (v < 0.75) & ((along / 0.012) % 1.0 < 0.4)
        return np.where(laces[..., None], np.clip(clothes["shoes"] * 0.6 + 0.3, 0, 1), col)
    return _head_texture(clothes, skin, fine, theta, v)


def _chest_print(rng, col, theta, v, colour):
    """A few coloured blocks on the front of a plain shirt."""
    out = col.copy()
    for _ in range(rng.integers(2, 5)):
        t0, t1 = np.sort(rng.uniform(-0.6, 0.6, 2))
        v0, v1 = np.sort(rng.uniform(0.5, 0.85, 2))
        c = colour * rng.uniform(0.6, 1.3) if rng.uniform() < 0.6 else rng.uniform(0.05, 0.95, 3)
        ang = np.angle(np.exp(1j * theta))
        box = (ang > t0) & (ang < t1) & (v > v0) & (v < v1)
        out = np.where(np.broadcast_to(box[..., None], out.shape), np.clip(c, 0, 1), out)
    return out


def _head_texture(clothes, skin, fine, theta, v):
    """Skin with hair (lower at the back), eyes, brows, nose and mouth at the front."""
    ang = np.angle(np.exp(1j * theta))  # -pi..pi, 0 = front, +pi/2 = the person's left
    hair = clothes["hair"] * (1 + 0.15 * fine[..., None])
    line = 0.42 + 0.36 * (1 + np.cos(ang)) / 2
    col = np.where((v > line)[..., None], hair, skin)
    dark = np.array([0.08, 0.06, 0.05])
    eyes = ((np.abs(ang) - 0.30) / 0.09) ** 2 + ((v - 0.62) / 0.025) ** 2 < 1
    brows = (np.abs(ang) > 0.15) & (np.abs(ang) < 0.45) & (v > 0.665) & (v < 0.69)
    mouth = (np.abs(ang) < 0.2) & (v > 0.40) & (v < 0.425)
    nose = (np.abs(ang) < 0.06) & (v > 0.46) & (v < 0.6)
    ears = ((np.abs(ang) - np.pi / 2) / 0.12) ** 2 + ((v - 0.57) / 0.07) ** 2 < 1
    col = np.where(eyes[..., None], dark, col)
    col = np.where(brows[..., None], clothes["hair"], col)
    col = np.where(mouth[..., None], skin * np.array([0.75, 0.45, 0.45]), col)
    col = np.where((nose | ears)[..., None], skin * 0.82, col)
    return col


# -- surface -------------------------------------------------------------------------

@dataclass
class _Surface:
    """The person's triangulated surface for one or more frames (fixed topology)."""

    verts: np.ndarray  # (F, V, 3)
    normals: np.ndarray  # (F, V, 3) unit
    uv: np.ndarray  # (V, 2) texture coordinates
    part: np.ndarray  # (V,) index into _PARTS
    tris: np.ndarray  # (T, 3)


def _tube(start, end, c1, c2, r0, r1, t, dome: float = 0.0):
    """A tapered elliptical cylinder over the axis fractions ``t`` (increasing), capped.

    ``dome`` > 0 rounds the far end inside the cylinder: over the last ``dome`` of the
    axis the radii shrink along a quarter ellipse (the head's crown), so the surface
    never leaves the model's limb.  Returns vertices and unit normals (F, V, 3),
    texture coordinates (u around, v = axis fraction) and triangles.  The seam column
    is duplicated (u = 0 and 1) and the caps have their own vertices so their normals
    are the axis.
    """
    n_along = len(t) - 1
    theta = 2 * np.pi * np.arange(_AROUND + 1) / _AROUND
    if dome > 0:
        x = np.clip((t - (1 - dome)) / dome, 0.0, 0.995)
        prof, dprof = np.sqrt(1 - x * x), np.where(t > 1 - dome, -x / np.sqrt(1 - x * x) / dome, 0.0)
    else:
        prof, dprof = np.ones_like(t), np.zeros_like(t)
    ra = (r0[0] + (r1[0] - r0[0]) * t) * prof
    rb = (r0[1] + (r1[1] - r0[1]) * t) * prof
    dra = (r1[0] - r0[0]) * prof + (r0[0] + (r1[0] - r0[0]) * t) * dprof
    drb = (r1[1] - r0[1]) * prof + (r0[1] + (r1[1] - r0[1]) * t) * dprof
    d = end - start  # (F, 3)
    cos, sin = np.cos(theta)[None, None, :, None], np.sin(theta)[None, None, :, None]
    e1, e2 = c1[:, None, None, :], c2[:, None, None, :]
    radial = cos * e1 * ra[None, :, None, None] + sin * e2 * rb[None, :, None, None]
    axis_pts = start[:, None, :] + t[None, :, None] * d[:, None, :]  # (F, L, 3)
    side = axis_pts[:, :, None, :] + radial
    # normal = dP/dtheta x dP/dt, oriented outwards
    dth = -sin * e1 * ra[None, :, None, None] + cos * e2 * rb[None, :, None, None]
    dt = d[:, None, None, :] + cos * e1 * dra[None, :, None, None] + sin * e2 * drb[None, :, None, None]
    n = np.cross(dth, dt)
    n *= np.sign(np.sum(n * radial, axis=-1, keepdims=True))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    f = start.shape[0]
    nv = (n_along + 1) * (_AROUND + 1)
    verts = [side.reshape(f, nv, 3)]
    norms = [n.reshape(f, nv, 3)]
    uu, vv = np.meshgrid(theta / (2 * np.pi), t)
    uv = [np.stack([uu.ravel(), vv.ravel()], axis=1)]
    grid = np.arange(nv).reshape(n_along + 1, _AROUND + 1)
    a, b, c, e = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    tris = [np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, c], -1).reshape(-1, 3)])]
    axis = d / np.linalg.norm(d, axis=-1, keepdims=True)
    base = nv
    u_mid = (theta[:-1] + theta[1:]) / (4 * np.pi)
    for row, sign in ((0, -1.0), (n_along, 1.0)):
        ring = side[:, row]  # (F, A+1, 3)
        centre = np.repeat(axis_pts[:, row:row + 1], _AROUND, axis=1)
        verts += [ring, centre]
        norms.append(np.broadcast_to(sign * axis[:, None, :], (f, 2 * _AROUND + 1, 3)))
        uv += [np.stack([theta / (2 * np.pi), np.full(_AROUND + 1, t[row])], axis=1),
               np.stack([u_mid, np.full(_AROUND, t[row])], axis=1)]
        i = np.arange(_AROUND)
        tris.append(np.stack([base + _AROUND + 1 + i, base + i, base + i + 1], axis=1))
        base += 2 * _AROUND + 1
    return (np.concatenate(verts, axis=1), np.concatenate(norms, axis=1),
            np.concatenate(uv), np.concatenate(tris))


def _ellipsoid(centre, axes, semi):
    """An ellipsoid with unit axes (F, 3, 3) (columns; the third is the polar axis).

    Texture u runs around the polar axis from the first axis, v from the -pole (0)
    to the +pole (1).
    """
    phi = np.linspace(np.pi, 0.0, _LAT + 1)
    theta = 2 * np.pi * np.arange(_LON + 1) / _LON
    ph, th = np.meshgrid(phi, theta, indexing="ij")
    s = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], axis=-1).reshape(-1, 3)
    verts = centre[:, None, :] + np.einsum("fij,vj->fvi", axes, s * semi)
    n = np.einsum("fij,vj->fvi", axes, s / semi)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    uv = np.stack([th.ravel() / (2 * np.pi), 1.0 - ph.ravel() / np.pi], axis=1)
    grid = np.arange(s.shape[0]).reshape(_LAT + 1, _LON + 1)
    a, b, c, e = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    tris = np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, c], -1).reshape(-1, 3)])
    return verts, n, uv, tris


def _person_surface(person: _Person, states, foot_centres, foot_axes) -> _Surface:
    """Triangulate the rendered body (model limbs plus extra parts) for each state."""
    model, shape = person.model, person.shape
    g = model.limb_geometry(states, whole=True)
    li = {name: i for i, name in enumerate(model.limb_names)}
    caps = _joint_caps(shape)
    pieces = []
    for name in _PARTS:
        if name == "head":  # rows crowd towards the crown
            i = li[name]
            t = _HEAD_FROM + (1 - _HEAD_FROM) * np.sin(np.linspace(0, np.pi / 2, _ALONG + 3))
            pieces.append(_tube(g.start[:, i], g.end[:, i], g.cross1[:, i], g.cross2[:, i],
                                g.radii0[i], g.radii1[i], t, dome=_CROWN))
        elif name in li:
            i = li[name]
            pieces.append(_tube(g.start[:, i], g.end[:, i], g.cross1[:, i], g.cross2[:, i],
                                g.radii0[i], g.radii1[i], np.linspace(0, 1, _ALONG + 1)))
        elif name == "neck":
            i = li["head"]
            end = g.start[:, i] + _NECK[0] * (g.end[:, i] - g.start[:, i])
            r = _NECK[1] * g.radii0[i]
            pieces.append(_tube(g.start[:, i], end, g.cross1[:, i], g.cross2[:, i], r, 0.92 * r,
                                np.linspace(0, 1, _ALONG + 1)))
        elif name.endswith("_hand"):
            i = li[name.replace("hand", "forearm")]
            axis = g.axis[:, i]
            semi = _hand_semi(shape.stature)
            frame = np.stack([g.cross1[:, i], g.cross2[:, i], axis], axis=2)
            pieces.append(_ellipsoid(g.end[:, i] + axis * 0.87 * semi[2], frame, semi))
        elif name.endswith("_foot"):
            k = 0 if name.startswith("right") else 1
            pieces.append(_ellipsoid(foot_centres[:, k], foot_axes[:, k], _FOOT_SEMI * shape.stature))
        else:
            upper = {"knee": "thigh", "elbow": "upper_arm", "shoulder": "upper_arm"}[name.split("_", 1)[1]]
            i = li[f"{name.split('_', 1)[0]}_{upper}"]
            at = g.start[:, i] if name.endswith("shoulder") else g.end[:, i]
            frame = np.stack([g.cross1[:, i], g.cross2[:, i], g.axis[:, i]], axis=2)
            pieces.append(_ellipsoid(at, frame, caps[name]))
    verts, norms, uvs, tris, part = [], [], [], [], []
    base = 0
    for p, (v, n, uv, t) in enumerate(pieces):
        verts.append(v)
        norms.append(n)
        uvs.append(uv)
        tris.append(t + base)
        part.append(np.full(v.shape[1], p))
        base += v.shape[1]
    return _Surface(np.concatenate(verts, axis=1), np.concatenate(norms, axis=1), np.concatenate(uvs),
                    np.concatenate(part), np.concatenate(tris))


# ----------------------------------------------------------------------------------
# gait

@dataclass
class _Gait:
    """One person's walking style; angles in radians, lengths in metres."""

    speed: float
    cadence: float  # steps per minute
    phase0: float  # the right leg's gait phase at t = 0 (0 = right heel strike)
    stance: float  # fraction of a stride each foot is on the floor
    flat_from: float  # heel rocker ends (foot flat) ...
    heel_off: float  # ... until the heel rises
    heel_pitch: float  # toe-up angle of the foot at heel strike
    toe_pitch: float  # toe-down angle at toe-off
    over: float  # stance fraction at which the pelvis passes over the ankle
    lift: float  # extra ankle height in early swing
    step_width: float
    toe_out: float
    bob: float  # peak-to-peak pelvis height variation
    sway: float  # lateral pelvis amplitude
    surge: float  # fractional forward speed variation
    pelvis_yaw: float
    pelvis_roll: float
    lean: float
    hip_rotation: float
    knee_min: float  # least knee flexion anywhere in the stride (sets the pelvis height)
    arm_swing: float
    arm_offset: float
    elbow_base: float
    elbow_swing: float
    arm_out: float
    arm_in: float
    head_down: float
    nod: float

    @property
    def frequency(self) -> float:
        """Strides per second."""
        return self.cadence / 120.0

    @property
    def step_length(self) -> float:
        return self.speed * 60.0 / self.cadence


def _draw_gait(rng, stature: float) -> _Gait:
    speed = rng.uniform(0.9, 1.4)
    deg = np.radians
    cadence = (95.0 + 25.0 * (speed - 0.9) / 0.5 + rng.uniform(-5, 5)) * np.sqrt(1.75 / stature)
    return _Gait(
        speed=speed, cadence=cadence, phase0=rng.uniform(), stance=rng.uniform(0.60, 0.63),
        flat_from=rng.uniform(0.08, 0.11), heel_off=rng.uniform(0.36, 0.42),
        heel_pitch=deg(rng.uniform(12, 20)), toe_pitch=deg(rng.uniform(45, 58)),
        over=rng.uniform(0.2, 0.24), lift=rng.uniform(0.03, 0.06) * stature / 1.75,
        step_width=rng.uniform(0.10, 0.15),
        toe_out=deg(rng.uniform(3, 9)), bob=rng.uniform(0.028, 0.04), sway=rng.uniform(0.012, 0.025),
        surge=rng.uniform(0.03, 0.07), pelvis_yaw=deg(rng.uniform(2, 4.5)), pelvis_roll=deg(rng.uniform(1.5, 3)),
        lean=deg(rng.uniform(2, 5)), hip_rotation=deg(rng.uniform(2, 4)), knee_min=deg(rng.uniform(4, 8)),
        arm_swing=deg(rng.uniform(19, 25) * (0.85 + 0.3 * (speed - 0.9) / 0.5)),
        arm_offset=deg(rng.uniform(-4, 2)),
        elbow_base=deg(rng.uniform(9, 14)), elbow_swing=deg(rng.uniform(14, 21)), arm_out=deg(rng.uniform(5, 9)),
        arm_in=deg(rng.uniform(3, 10)), head_down=deg(rng.uniform(2, 8)), nod=deg(rng.uniform(1, 2.5)),
    )


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _min_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x * x)


class _Rocker:
    """The sagittal section of an ellipsoid foot rolling on the floor without slipping.

    For a pitch (toe up positive) it gives the foot centre relative to the floor point
    that was under the centre when the foot was flat: the sole's lowest point is on
    the floor and the floor contact has advanced by the unrolled arc length.
    """

    def __init__(self, semi_len: float, semi_h: float):
        self.a, self.c = semi_len, semi_h
        self.grid = np.radians(np.linspace(-80, 50, 1301))
        sx, sz = self._support(self.grid)
        step = np.hypot(np.diff(sx), np.diff(sz))
        arc = np.concatenate([[0.0], np.cumsum(step)])
        zero = np.interp(0.0, self.grid, arc)
        self.floor = -(arc - zero)  # toe up rolls back onto the heel: the contact moves back

    def _support(self, pitch):
        """Lowest point of the section in the foot frame (forward, up)."""
        gx, gz = -np.sin(pitch), -np.cos(pitch)  # world down in foot coordinates
        norm = np.sqrt((self.a * gx) ** 2 + (self.c * gz) ** 2)
        return self.a ** 2 * gx / norm, self.c ** 2 * gz / norm

    def centre(self, pitch):
        """Foot centre (forward, up) relative to the flat-foot contact point."""
        sx, sz = self._support(pitch)
        cx = np.interp(pitch, self.grid, self.floor) - (np.cos(pitch) * sx - np.sin(pitch) * sz)
        cz = -(np.sin(pitch) * sx + np.cos(pitch) * sz)
        return cx, cz


def _stance_pitch(g: _Gait, q):
    """Foot pitch during stance at stance fraction q in [0, g.stance)."""
    heel = g.heel_pitch * (1 - _smooth(q / g.flat_from))
    toe = -g.toe_pitch * _smooth((q - g.heel_off) / (g.stance - g.heel_off))
    return np.where(q < g.flat_from, heel, np.where(q < g.heel_off, 0.0, toe))


def _swing_pitch(g: _Gait, tau):
    return np.where(tau < 0.5, -g.toe_pitch * (1 - _smooth(tau / 0.5)), g.heel_pitch * _smooth((tau - 0.5) / 0.5))


def _pelvis(g: _Gait, t, t_mid: float):
    """Pelvis path coordinate s, lateral offset, height change, yaw, pitch, roll (relative to the path)."""
    q = g.phase0 + g.frequency * t  # right leg phase, unwrapped
    w = 2 * np.pi * q
    # highest and slowest when the stance leg is vertical (an inverted pendulum)
    top = 2 * w - 4 * np.pi * g.over
    s = g.speed * (t - t_mid) - g.surge * g.speed / (4 * np.pi * g.frequency) * np.sin(top)
    lateral = -g.sway * np.sin(w)
    dz = 0.5 * g.bob * np.cos(top)
    yaw = g.pelvis_yaw * np.cos(w)
    pitch = g.lean + np.radians(0.8) * np.cos(2 * w - 4 * np.pi * 0.1)
    roll = -g.pelvis_roll * np.sin(w)
    return s, lateral, dz, yaw, pitch, roll


def _foot_track(g: _Gait, stature: float, t, t_mid: float, side: int):
    """Ankle in path coordinates (s, lateral, z), foot pitch and the step's path coordinate.

    ``side`` is 0 for the right foot, 1 for the left.  Footsteps are placed so that the
    pelvis passes over the ankle at stance fraction ``g.over``, early in the flat-foot
    phase: later placement would make the leading leg reach further than a 3-4 cm
    pelvis bob allows.
    """
    rocker = _Rocker(_FOOT_SEMI[2] * stature, _FOOT_SEMI[0] * stature)
    fx, fz = _FOOT_FORWARD * stature, (_FOOT_DROP - _FOOT_SEMI[0]) * stature
    q = g.phase0 + g.frequency * t - 0.5 * side
    k = np.floor(q)
    frac = q - k

    def anchor(step):
        return _pelvis(g, (step + g.over - g.phase0 + 0.5 * side) / g.frequency, t_mid)[0]

    def pose(step, pitch):
        """Ankle (s, z) of the foot of ``step`` rolled to ``pitch``."""
        cx, cz = rocker.centre(pitch)
        x0 = anchor(step) + fx
        ax = x0 + cx - fx * np.cos(pitch) - fz * np.sin(pitch)
        az = cz - fx * np.sin(pitch) + fz * np.cos(pitch)
        return ax, az

    stance = frac < g.stance
    pitch_st = _stance_pitch(g, frac)
    s_st, z_st = pose(k, pitch_st)
    tau = (frac - g.stance) / (1 - g.stance)
    s0, z0 = pose(k, -g.toe_pitch)
    s1, z1 = pose(k + 1, g.heel_pitch)
    m = _min_jerk(tau)
    s_sw = s0 + (s1 - s0) * m
    z_sw = z0 + (z1 - z0) * m + g.lift * 256 / 27 * tau * (1 - tau) ** 3
    pitch_sw = _swing_pitch(g, tau)
    s = np.where(stance, s_st, s_sw)
    z = np.where(stance, z_st, z_sw)
    pitch = np.where(stance, pitch_st, pitch_sw)
    heading_s = np.where(stance, anchor(k), anchor(k) + (anchor(k + 1) - anchor(k)) * m)
    lateral = np.full_like(t, (0.5 if side else -0.5) * g.step_width)
    return s, lateral, z, pitch, heading_s, ~stance


def _foot_frames(g: _Gait, stature: float, path: "_Path", t, t_mid: float):
    """World ankles (F, 2, 3), foot ellipsoid centres (F, 2, 3) and unit axes (F, 2, 3, 3)."""
    ankles, centres, axes = [], [], []
    fx, fz = _FOOT_FORWARD * stature, (_FOOT_DROP - _FOOT_SEMI[0]) * stature
    semi = _FOOT_SEMI * stature
    for side in (0, 1):
        s, lat, z, pitch, heading_s, swing = _foot_track(g, stature, t, t_mid, side)
        yaw = path.heading(heading_s) + (1 if side else -1) * g.toe_out
        ankle = np.concatenate([path.point(s, lat), z[:, None]], axis=1)
        ef = np.stack([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)], axis=1)
        eu = np.stack([-np.cos(yaw) * np.sin(pitch), -np.sin(yaw) * np.sin(pitch), np.cos(pitch)], axis=1)
        el = np.cross(eu, ef)
        frame = np.stack([-eu, el, ef], axis=2)  # ellipsoid axes: down (sole), left, forward
        centre = ankle + fx * ef - fz * eu
        # a swinging foot keeps 8 mm above the floor
        low = centre[:, 2] - np.sqrt(np.sum((frame[:, 2, :] * semi) ** 2, axis=1))
        lift = np.where(swing, np.maximum(0.008 - low, 0.0), 0.0)
        ankle[:, 2] += lift
        centre[:, 2] += lift
        ankles.append(ankle)
        centres.append(centre)
        axes.append(frame)
    return np.stack(ankles, 1), np.stack(centres, 1), np.stack(axes, 1)


def _outward_sign(model: BodyModel, dof: str, flex: str | None = None) -> float:
    """+1 if increasing the right-side ``dof`` moves its limb's end away from the body.

    Resolves the model's axis conventions numerically (abduction, and rotation with
    the distal joint flexed so the rotation shows), so this module follows body.py.
    """
    s = np.repeat(model.neutral_state()[None], 2, axis=0)
    if flex:
        s[:, model.dof_index(flex)] = 1.2
    s[1, model.dof_index(dof)] = 0.2
    end = "right_wrist" if "shoulder" in dof else "right_ankle"
    y = model.joint_positions(s)[:, JOINT_NAMES.index(end), 1]
    return 1.0 if y[1] < y[0] else -1.0


def _upper_body(g: _Gait, model: BodyModel, t, pitch, roll):
    """Arm, head and hip-rotation angles (name -> array)."""
    out = {}
    q = g.phase0 + g.frequency * t
    abd = _outward_sign(model, "right_shoulder_abduction")
    ext = _outward_sign(model, "right_shoulder_rotation", "right_elbow_flexion")
    hip_ext = _outward_sign(model, "right_hip_rotation", "right_knee_flexion")
    for side, offset in (("right", 0.0), ("left", 0.5)):
        w = 2 * np.pi * (q - offset)
        out[f"{side}_shoulder_flexion"] = g.arm_offset + g.arm_swing * np.cos(w - 2 * np.pi * 0.55) + pitch
        out[f"{side}_elbow_flexion"] = g.elbow_base + g.elbow_swing * (1 + np.cos(w - 2 * np.pi * 0.6)) / 2
        out[f"{side}_shoulder_abduction"] = abd * (g.arm_out + np.radians(1.0) * np.cos(2 * w))
        out[f"{side}_shoulder_rotation"] = -ext * g.arm_in
        out[f"{side}_hip_rotation"] = hip_ext * g.hip_rotation * np.sin(w)
    out["neck_flexion"] = g.head_down - pitch + g.nod * np.cos(4 * np.pi * q)
    out["neck_lateral"] = 0.8 * roll
    return out


def _leg_ik(model: BodyModel, states: np.ndarray, ankles: np.ndarray) -> np.ndarray:
    """Hip flexion, hip abduction and knee flexion putting each ankle at ``ankles`` (F, 2, 3).

    The knee angle follows from the hip-ankle distance (law of cosines); the two hip
    angles that aim the leg are found by Gauss-Newton on the model's own kinematics,
    so any axis convention of body.py is honoured.
    """
    s = states.copy()
    sides = ("right", "left")
    ia = [JOINT_NAMES.index(f"{sd}_ankle") for sd in sides]
    ih = [JOINT_NAMES.index(f"{sd}_hip") for sd in sides]
    hip_dofs = np.array([[model.dof_index(f"{sd}_hip_flexion"), model.dof_index(f"{sd}_hip_abduction")]
                         for sd in sides])
    for k, sd in enumerate(sides):
        l1 = model.shape.segments[f"{sd}_thigh"][0]
        l2 = model.shape.segments[f"{sd}_calf"][0]
        hip = model.joint_positions(s)[:, ih[k]]
        d2 = np.sum((ankles[:, k] - hip) ** 2, axis=1)
        cos_k = np.clip((d2 - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
        s[:, model.dof_index(f"{sd}_knee_flexion")] = np.arccos(cos_k)
    eps = 1e-6
    for _ in range(10):
        pos = model.joint_positions(s)[:, ia]
        err = ankles - pos  # (F, 2, 3)
        jac = np.empty(err.shape + (2,))
        for c in range(2):
            sd = s.copy()
            sd[:, hip_dofs[:, c]] += eps
            jac[..., c] = (model.joint_positions(sd)[:, ia] - pos) / eps
        jtj = np.einsum("fsic,fsid->fscd", jac, jac) + 1e-9 * np.eye(2)
        step = np.linalg.solve(jtj, np.einsum("fsic,fsi->fsc", jac, err)[..., None])[..., 0]
        s[:, hip_dofs[:, 0]] += np.clip(step[..., 0], -0.5, 0.5)
        s[:, hip_dofs[:, 1]] += np.clip(step[..., 1], -0.5, 0.5)
    return s


def _root_and_upper(g: _Gait, model: BodyModel, path: "_Path", t, t_mid: float, z0: float):
    s, lat, dz, yaw, pitch, roll = _pelvis(g, t, t_mid)
    states = np.zeros((len(t), model.dim))
    xy = path.point(s, lat)
    states[:, model.dof_index("x")] = xy[:, 0]
    states[:, model.dof_index("y")] = xy[:, 1]
    states[:, model.dof_index("z")] = z0 + dz
    states[:, model.dof_index("yaw")] = path.heading(s) + yaw
    states[:, model.dof_index("pitch")] = pitch
    states[:, model.dof_index("roll")] = roll
    for name, value in _upper_body(g, model, t, pitch, roll).items():
        states[:, model.dof_index(name)] = value
    return states


def _pelvis_height(g: _Gait, person: _Person) -> float:
    """The highest mean pelvis height keeping every knee flexed by at least knee_min.

    Evaluated over one stride on a straight path; the leg can reach an ankle at
    distance sqrt(l1^2 + l2^2 + 2 l1 l2 cos(knee)) from the hip.
    """
    model, h = person.model, person.stature
    t = np.arange(400) / 400 / g.frequency
    path = _Path(np.zeros(2), 0.0, 0.0)
    states = _root_and_upper(g, model, path, t, 0.0, 0.0)
    ankles, _, _ = _foot_frames(g, h, path, t, 0.0)
    joints = model.joint_positions(states)
    bound = np.inf
    for k, sd in enumerate(("right", "left")):
        l1 = model.shape.segments[f"{sd}_thigh"][0]
        l2 = model.shape.segments[f"{sd}_calf"][0]
        reach = np.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * np.cos(g.knee_min))
        hip = joints[:, JOINT_NAMES.index(f"{sd}_hip")]
        dxy2 = np.sum((hip[:, :2] - ankles[:, k, :2]) ** 2, axis=1)
        bound = min(bound, float(np.min(ankles[:, k, 2] + np.sqrt(reach ** 2 - dxy2) - hip[:, 2])))
    return bound


def _walk(g: _Gait, person: _Person, path: "_Path", t, z0: float):
    """Model states (F, 24) and feet (centres, axes) of the person walking ``path``."""
    t_mid = (t[0] + t[-1]) / 2
    states = _root_and_upper(g, person.model, path, t, t_mid, z0)
    ankles, centres, axes = _foot_frames(g, person.stature, path, t, t_mid)
    return _leg_ik(person.model, states, ankles), (centres, axes)


# ----------------------------------------------------------------------------------
# path and cameras

class _Path:
    """A constant-curvature arc through ``middle`` (path coordinate 0) with ``heading`` there."""

    def __init__(self, middle, heading: float, curvature: float):
        self.middle = np.asarray(middle, dtype=float)
        self.mid_heading = float(heading)
        self.curvature = float(curvature)

    def heading(self, s):
        return self.mid_heading + self.curvature * np.asarray(s, dtype=float)

    def point(self, s, lateral=0.0):
        """World (x, y) of path coordinate ``s`` moved ``lateral`` metres to the left."""
        s = np.asarray(s, dtype=float)
        half = 0.5 * self.curvature * s
        chord = s * np.sinc(half / np.pi)
        ang = self.mid_heading + half
        h = self.heading(s)
        lateral = np.asarray(lateral, dtype=float)
        return np.stack([self.middle[0] + chord * np.cos(ang) - lateral * np.sin(h),
                         self.middle[1] + chord * np.sin(ang) + lateral * np.cos(h)], axis=-1)


def _draw_path(rng, length: float) -> _Path:
    heading = rng.uniform(0, 2 * np.pi)
    middle = rng.uniform(-0.4, 0.4, 2)
    if length <= 3.2:
        curvature = rng.uniform(-0.06, 0.06)
    else:
        curvature = rng.choice([-1.0, 1.0]) / rng.uniform(1.3, 1.5)
    # for a circle, centre the walk on the circle's centre
    if abs(curvature) > 0.3 and length > np.pi / abs(curvature):
        middle = middle - np.array([-np.sin(heading), np.cos(heading)]) / curvature
    return _Path(middle, heading, curvature)


def _draw_cameras(rng, names, path: _Path, walk: np.ndarray, stature: float, width: int, height: int):
    """Tsai cameras around the walk ``walk`` (pelvis positions, (F, 2)); see the module docstring.

    The focal length makes the person 255-295 px tall (245-265 round a circle, where
    distances vary more) at the geometric mean of their nearest and farthest
    distance.  Each camera is then aimed like a camera operator would: the walk's
    extent is centred in the image, give or take a random framing offset.  Whether
    everything fits is checked by :func:`_fits`.
    """
    centre = walk.mean(axis=0)
    circle = np.linalg.norm(walk - centre, axis=1).max() > 2.0
    distance, size = ((6.5, 7.5), (245, 265)) if circle else ((4.2, 6.8), (255, 295))
    h = path.mid_heading
    side = rng.choice([-1.0, 1.0])
    corner_px = np.hypot(width / 2, height / 2)
    ends = np.concatenate([np.column_stack([walk, np.zeros(len(walk))]),
                           np.column_stack([walk, np.full(len(walk), stature)])])
    cams = []
    for k, name in enumerate(names):
        if k == 0:
            az, elev = h + side * (np.pi / 2 + rng.uniform(-0.2, 0.2)), rng.uniform(1.0, 1.8)
        elif k == 1:
            az, elev = h + rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 0.95), rng.uniform(0.8, 2.0)
        elif k == 2:
            az, elev = h + rng.choice([-1.0, 1.0]) * (np.pi - rng.uniform(0.3, 0.7)), rng.uniform(1.9, 2.5)
        else:
            az, elev = rng.uniform(0, 2 * np.pi), rng.uniform(0.8, 2.5)
        dist = rng.uniform(*distance)
        pos = np.array([centre[0] + dist * np.cos(az), centre[1] + dist * np.sin(az), elev])
        reach = np.linalg.norm(np.column_stack([walk, np.full(len(walk), 1.0)]) - pos, axis=1)
        f_px = rng.uniform(*size) * np.sqrt(reach.min() * reach.max()) / stature
        f_mm = float(np.clip(f_px * PIXEL_MM, 6.0, 12.0))
        cx, cy = width / 2 + rng.uniform(-10, 10), height / 2 + rng.uniform(-10, 10)
        fpx = f_mm / PIXEL_MM
        aim = np.array([width / 2 - cx + rng.uniform(-40, 40), height / 2 - cy + rng.uniform(-25, 25)]) / fpx
        target = np.array([*centre, stature / 2])
        for _ in range(4):
            rot, _ = look_at(pos, target)
            pc = (ends - pos) @ rot.T
            xy = pc[:, :2] / pc[:, 2:]
            offset = (xy.min(axis=0) + xy.max(axis=0)) / 2 - aim
            target = target + np.linalg.norm(target - pos) * (offset[0] * rot[0] + offset[1] * rot[1])
        roll = rng.uniform(-0.035, 0.035)
        spin = np.array([[np.cos(roll), -np.sin(roll), 0.0], [np.sin(roll), np.cos(roll), 0.0], [0.0, 0.0, 1.0]])
        rot = spin @ rot
        trans = -rot @ pos
        r_mm = corner_px * PIXEL_MM
        kappa = rng.choice([-1.0, 1.0]) * np.exp(rng.uniform(np.log(3.0), np.log(15.0))) / (corner_px * r_mm ** 2)
        rx, ry, rz = angles_zyx(rot)
        cams.append(TsaiCamera(
            name, width, height, ncx=float(width), nfx=float(width), dx=PIXEL_MM, dy=PIXEL_MM, dpx=PIXEL_MM,
            dpy=PIXEL_MM, cx=cx, cy=cy, sx=1.0 + rng.uniform(-0.006, 0.006), f=f_mm, kappa1=float(kappa),
            tx=trans[0] * 1000, ty=trans[1] * 1000, tz=trans[2] * 1000, rx=rx, ry=ry, rz=rz))
    return cams


def _surface_chunks(person: _Person, states, feet, chunk: int = 40):
    centres, axes = feet
    for k in range(0, len(states), chunk):
        yield k, _person_surface(person, states[k:k + chunk], centres[k:k + chunk], axes[k:k + chunk])


def _fits(cams, person, states, feet, width, height) -> bool:
    """Every vertex of every frame at least VIEW_MARGIN px inside every image, sensible size.

    A cheap pass over every 8th vertex of every 4th frame rejects most bad draws
    before the exact pass over everything.
    """
    for step, stride in ((4, 8), (1, 1)):
        for _, surf in _surface_chunks(person, states[::step], (feet[0][::step], feet[1][::step])):
            verts = surf.verts[:, ::stride]
            for cam in cams:
                if np.min(np.linalg.norm(verts - cam.center, axis=-1)) < 2.0:
                    return False
                uv = cam.project(verts)
                if not np.all(np.isfinite(uv)):
                    return False
                lo, hi = uv.min(axis=1), uv.max(axis=1)
                if (lo.min(axis=0) < VIEW_MARGIN).any() or hi[:, 0].max() > width - 1 - VIEW_MARGIN \
                        or hi[:, 1].max() > height - 1 - VIEW_MARGIN:
                    return False
                tall = hi[:, 1] - lo[:, 1]
                if tall.min() < HEIGHT_PX[0] or tall.max() > HEIGHT_PX[1]:
                    return False
    return True


# ----------------------------------------------------------------------------------
# the scene: boxes with procedural materials, ray-cast

Material = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""Albedo (N, 3) of points on a box: face (N,) = 2 * axis + (1 if the + side), and the
face's own coordinates a, b in metres from the box's low corner along its other two
axes (in axis order, so b is the height on vertical faces)."""


@dataclass
class _Box:
    """An oriented box (yaw about z only).  ``inside`` boxes (the room) are seen from within."""

    centre: np.ndarray
    yaw: float
    half: np.ndarray
    material: Material
    inside: bool = False

    @property
    def rotation(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def corners(self) -> np.ndarray:
        """(8, 3) world corners, index 4 ix + 2 iy + iz (0 = low side, 1 = high side)."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        return self.centre + (signs * self.half) @ self.rotation.T

    def footprint_distance(self, xy: np.ndarray) -> np.ndarray:
        """Horizontal distance from points (N, 2) to the box's footprint (0 inside)."""
        local = (xy - self.centre[:2]) @ self.rotation[:2, :2]
        return np.linalg.norm(np.maximum(np.abs(local) - self.half[:2], 0.0), axis=1)

    def segment_hits(self, origins: np.ndarray, ends: np.ndarray, grow: float = 0.03) -> np.ndarray:
        """Whether segments origin -> end (N, 3) pass through the box grown by ``grow``."""
        o = (origins - self.centre) @ self.rotation
        d = (ends - origins) @ self.rotation
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)
        h = self.half + grow
        t1, t2 = (-h - o) / d, (h - o) / d
        near = np.minimum(t1, t2).max(axis=1)
        far = np.maximum(t1, t2).min(axis=1)
        return (near <= far) & (far >= 0.0) & (near <= 1.0)


@dataclass
class _Scene:
    room: _Box
    boxes: list
    countertop: _Box


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray, wrap: bool = True) -> np.ndarray:
    """Bilinear lookup of ``image`` (H, W[, C]) at texel coordinates x, y (wrapping or clamped)."""
    h, w = image.shape[:2]
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    if wrap:
        xs, ys = (x0 % w, (x0 + 1) % w), (y0 % h, (y0 + 1) % h)
    else:
        xs = (np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1))
        ys = (np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1))
    if image.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    return ((image[ys[0], xs[0]] * (1 - fx) + image[ys[0], xs[1]] * fx) * (1 - fy)
            + (image[ys[1], xs[0]] * (1 - fx) + image[ys[1], xs[1]] * fx) * fy)


class _Noise:
    """Tileable noise textures sampled in metres."""

    def __init__(self, rng):
        self.fine = _periodic_noise(rng, 256, 256, 1.0)
        self.coarse = _periodic_noise(rng, 128, 128, 6.0)

    def __call__(self, a, b, metres: float, coarse: bool = False):
        tex = self.coarse if coarse else self.fine
        n = tex.shape[0]
        return _sample(tex, a / metres * n, b / metres * n)


def _paint(colour, noise: _Noise, amount: float = 0.03) -> Material:
    colour = np.asarray(colour, dtype=np.float32)

    def material(face, a, b):
        return colour * (1 + amount * noise(a, b, 0.8) + amount * noise(a, b, 4.0, coarse=True))[:, None]
    return material


def _picture(image: np.ndarray, front: int, size: tuple, frame) -> Material:
    """``image`` on face ``front`` (spanning ``size`` = its (a, b) extent), ``frame`` elsewhere."""
    frame_colour = np.asarray(frame, dtype=np.float32)
    h, w = image.shape[:2]

    def material(face, a, b):
        out = np.broadcast_to(frame_colour, (a.size, 3)).copy()
        on = face == front
        out[on] = _sample(image, a[on] / size[0] * w - 0.5, (1 - b[on] / size[1]) * h - 0.5, wrap=False)
        return out
    return material


def _cabinet(body, top, noise: _Noise, doors: float, top_face: int = 5) -> Material:
    """Cabinet fronts: door gaps every ``doors`` metres, a drawer line, a dark kick plate."""
    body = np.asarray(body, dtype=np.float32)
    top = np.asarray(top, dtype=np.float32)

    def material(face, a, b):
        out = body * (1 + 0.02 * noise(a, b, 0.8))[:, None]
        gap = (np.abs((a / doors + 0.5) % 1.0 - 0.5) * doors < 0.004) | (np.abs(b - 0.72) < 0.003)
        out = np.where(gap[:, None], body * 0.45, out)
        out = np.where((b < 0.1)[:, None], np.float32(0.12), out)
        speck = np.clip(noise(a, b, 0.3) - 1.6, 0, 1)[:, None]
        granite = top * (1 + 0.25 * noise(a, b, 0.5))[:, None] + 0.5 * speck
        return np.where((face == top_face)[:, None], granite, out)
    return material


def _crate(colour, noise: _Noise, size: np.ndarray) -> Material:
    """A cardboard box: darker along the edges, a tape strip across the top."""
    colour = np.asarray(colour, dtype=np.float32)
    ext = 2 * size

    def material(face, a, b):
        axis = face // 2
        others = np.array([[1, 2], [0, 2], [0, 1]])[axis]
        ea, eb = ext[others[:, 0]], ext[others[:, 1]]
        edge = np.minimum(np.minimum(a, ea - a), np.minimum(b, eb - b))
        out = colour * (1 + 0.05 * noise(a, b, 0.6))[:, None] * np.where(edge < 0.015, 0.8, 1.0)[:, None]
        tape = (face == 5) & (np.abs(b - eb / 2) < 0.025)
        return np.where(tape[:, None], colour * 1.25, out)
    return material


def _poster(rng, w_m: float, h_m: float) -> np.ndarray:
    """A random poster: coloured background, shapes, a title bar and lines of 'text'."""
    w, h = max(int(w_m * 300), 8), max(int(h_m * 300), 8)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = rng.uniform(0.1, 0.95, 3)
    for _ in range(rng.integers(2, 7)):
        c = tuple(float(v) for v in rng.uniform(0, 1, 3))
        if rng.uniform() < 0.5:
            p0 = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            p1 = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            cv2.rectangle(img, p0, p1, c, -1)
        else:
            centre = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
            cv2.circle(img, centre, int(rng.uniform(0.05, 0.3) * w), c, -1)
    ink = tuple(float(v) for v in (rng.uniform(0, 0.2, 3) if rng.uniform() < 0.6 else rng.uniform(0.8, 1, 3)))
    cv2.rectangle(img, (int(0.08 * w), int(0.06 * h)), (int(0.92 * w), int(0.16 * h)), ink, -1)
    y = 0.7 * h
    while y < 0.94 * h:
        x = 0.08 * w
        while x < 0.9 * w:
            word = rng.uniform(0.03, 0.12) * w
            cv2.rectangle(img, (int(x), int(y)), (int(min(x + word, 0.92 * w)), int(y + 0.012 * h + 2)), ink, -1)
            x += word + 0.02 * w
        y += 0.045 * h
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (0.95, 0.95, 0.95), max(2, w // 60))
    return img


def _bookcase(rng, w_m: float, h_m: float, wood) -> np.ndarray:
    """The front of a bookcase: frame, shelves and rows of books of random colours."""
    px = 250
    w, h = int(w_m * px), int(h_m * px)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = np.asarray(wood) * 0.35
    board = int(0.025 * px)
    shelves = np.linspace(0, h - 1, int(h_m / rng.uniform(0.3, 0.4)) + 2).astype(int)
    for top, bottom in zip(shelves[:-1], shelves[1:]):
        x = board
        while x < w - board:
            bw = int(rng.uniform(0.02, 0.05) * px)
            bh = int((bottom - top - board) * rng.uniform(0.6, 0.95))
            if rng.uniform() < 0.12:
                x += bw * 2
                continue
            c = tuple(float(v) for v in rng.uniform(0.05, 0.85, 3))
            cv2.rectangle(img, (x, bottom - bh), (min(x + bw, w - board), bottom), c, -1)
            x += bw + 1
        cv2.rectangle(img, (0, bottom - board // 2), (w - 1, bottom + board // 2),
                      tuple(float(v) for v in wood), -1)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), tuple(float(v) for v in wood), board)
    return img


def _whiteboard(rng, w_m: float, h_m: float) -> np.ndarray:
    w, h = int(w_m * 250), int(h_m * 250)
    img = np.full((h, w, 3), 0.93, dtype=np.float32)
    for _ in range(rng.integers(4, 12)):
        steps = rng.normal(0, 0.05 * w, (rng.integers(3, 8), 2))
        pts = np.cumsum(steps, axis=0) + rng.uniform(0.1, 0.9, 2) * (w, h)
        c = ((0.1, 0.1, 0.5), (0.05, 0.05, 0.05), (0.6, 0.1, 0.1), (0.1, 0.45, 0.15))[rng.integers(4)]
        cv2.polylines(img, [pts.astype(np.int32)], False, c, 2)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (0.55, 0.55, 0.57), max(3, w // 80))
    return img


def _door(w_m: float, h_m: float, colour) -> np.ndarray:
    w, h = int(w_m * 200), int(h_m * 200)
    c = tuple(float(v) for v in colour)
    img = np.empty((h, w, 3), dtype=np.float32)
    img[:] = colour
    dark = tuple(float(v) * 0.7 for v in colour)
    for y0, y1 in ((0.08, 0.45), (0.55, 0.92)):
        cv2.rectangle(img, (int(0.15 * w), int(y0 * h)), (int(0.85 * w), int(y1 * h)), dark, 3)
    cv2.rectangle(img, (int(0.78 * w), int(0.5 * h)), (int(0.9 * w), int(0.52 * h)), (0.75, 0.75, 0.72), -1)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), tuple(v * 0.6 for v in c), max(4, w // 25))
    return img


def _window(rng, w_m: float, h_m: float) -> np.ndarray:
    w, h = int(w_m * 200), int(h_m * 200)
    sky = np.linspace(0.95, 0.75, h)[:, None, None] * np.array([0.85, 0.92, 1.0])
    img = np.broadcast_to(sky, (h, w, 3)).astype(np.float32).copy()
    frame = tuple(float(v) for v in ((0.92, 0.92, 0.9) if rng.uniform() < 0.5 else (0.25, 0.25, 0.27)))
    for k in range(1, int(rng.integers(2, 4))):
        cv2.line(img, (int(k * w / 3), 0), (int(k * w / 3), h), frame, max(3, w // 60))
    cv2.line(img, (0, h // 2), (w, h // 2), frame, max(3, w // 60))
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), frame, max(6, w // 30))
    return img


def _room_material(rng, noise: _Noise) -> Material:
    """Floor tiles or planks, four painted walls (baseboard, sometimes a dado), a ceiling with lights."""
    walls = [np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.6, 0.9)), 0, 1) for _ in range(4)]
    dado = [(rng.uniform(0.7, 1.1),
             np.clip(_hsv(rng.uniform(), rng.uniform(0.1, 0.4), rng.uniform(0.3, 0.7)), 0, 1))
            if rng.uniform() < 0.4 else None for _ in range(4)]
    trim = np.array([0.15, 0.14, 0.13]) if rng.uniform() < 0.5 else np.array([0.9, 0.9, 0.88])
    planks = rng.uniform() < 0.5
    floor = np.clip(_hsv(rng.uniform(0.05, 0.12), rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.6)), 0, 1) if planks \
        else np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.45, 0.85)), 0, 1)
    table = rng.normal(0, 1, (64, 64)).astype(np.float32)
    tile = rng.uniform(0.3, 0.6)
    grout = np.clip(floor * rng.uniform(0.4, 1.4), 0, 1)
    plank_w, plank_l = rng.uniform(0.12, 0.22), rng.uniform(0.8, 1.6)
    ceiling = np.array([0.9, 0.9, 0.88])
    panel = rng.uniform(1.5, 2.5)

    def material(face, a, b):
        out = np.empty((a.size, 3), dtype=np.float32)
        for f in range(4):
            on = face == f
            if not on.any():
                continue
            aa, bb = a[on], b[on]
            col = walls[f] * (1 + 0.025 * noise(aa, bb, 0.8) + 0.03 * noise(aa, bb, 6.0, coarse=True))[:, None]
            if dado[f] is not None:
                height, colour = dado[f]
                col = np.where((bb < height)[:, None], colour, col)
                col = np.where((np.abs(bb - height) < 0.02)[:, None], trim, col)
            out[on] = np.where((bb < 0.1)[:, None], trim, col)
        on = face == 4
        aa, bb = a[on], b[on]
        if planks:
            row = np.floor(bb / plank_w).astype(np.int64)
            shift = table[row % 64, 7] * plank_l
            col_i = np.floor((aa + shift) / plank_l).astype(np.int64)
            base = floor * (1 + 0.1 * table[row % 64, col_i % 64])[:, None]
            grain = noise(aa, bb * 20, 1.0)
            col = base * (1 + 0.06 * grain)[:, None]
            seam = (np.abs(bb / plank_w - np.round(bb / plank_w)) * plank_w < 0.002) | \
                   (np.abs((aa + shift) / plank_l - np.round((aa + shift) / plank_l)) * plank_l < 0.003)
        else:
            ix, iy = np.floor(aa / tile).astype(np.int64), np.floor(bb / tile).astype(np.int64)
            col = floor * (1 + 0.06 * table[ix % 64, iy % 64] + 0.03 * noise(aa, bb, 0.8))[:, None]
            seam = (np.abs(aa / tile - np.round(aa / tile)) * tile < 0.004) | \
                   (np.abs(bb / tile - np.round(bb / tile)) * tile < 0.004)
        out[on] = np.where(seam[:, None], grout if not planks else floor * 0.5, col)
        on = face == 5
        aa, bb = a[on], b[on]
        lamp = (np.abs((aa / panel) % 1.0 - 0.5) < 0.15) & (np.abs((bb / panel) % 1.0 - 0.5) < 0.3)
        # the ceiling faces away from the key light: its lamps and their bounce light it
        plaster = 1.6 * ceiling * (1 + 0.02 * noise(aa, bb, 0.8))[:, None]
        out[on] = np.where(lamp[:, None], np.float32(3.0), plaster)
        return out
    return material


def _person_targets(person: _Person, states, feet) -> np.ndarray:
    """Points on the person's surface (every 2nd frame, a subset of vertices) for occlusion tests."""
    pts = []
    for k, surf in _surface_chunks(person, states[::2], (feet[0][::2], feet[1][::2])):
        pts.append(surf.verts[:, ::17].reshape(-1, 3))
    return np.concatenate(pts)


class _Placer:
    """Accepts boxes that keep off the walk (0.6 m), the cameras (1.2 m) and each other, and hide nothing."""

    def __init__(self, cams, room: _Box, corridor: np.ndarray, targets: np.ndarray):
        self.cams = cams
        self.room = room
        self.corridor = corridor
        self.targets = targets
        self.floor_boxes: list[_Box] = []

    def hides(self, box: _Box) -> bool:
        for cam in self.cams:
            origins = np.broadcast_to(cam.center, self.targets.shape)
            if box.segment_hits(origins, self.targets).any():
                return True
        return False

    def inside_room(self, box: _Box) -> bool:
        local = (box.corners()[:, :2] - self.room.centre[:2]) @ self.room.rotation[:2, :2]
        return bool(np.all(np.abs(local) <= self.room.half[:2] + 1e-6))

    def overlaps(self, box: _Box) -> bool:
        for other in self.floor_boxes:
            # separating axis test of the two footprints, 5 cm apart at least
            for axis_box in (box, other):
                for axis in axis_box.rotation[:2, :2].T:
                    pa = box.corners()[::2, :2] @ axis
                    pb = other.corners()[::2, :2] @ axis
                    if pa.max() + 0.05 < pb.min() or pb.max() + 0.05 < pa.min():
                        break
                else:
                    continue
                break
            else:
                return True
        return False

    def accept(self, box: _Box, clearance: float = 0.6) -> bool:
        cams_xy = np.array([c.center[:2] for c in self.cams])
        if not self.inside_room(box) or box.footprint_distance(self.corridor).min() < clearance \
                or box.footprint_distance(cams_xy).min() < 1.2 or self.overlaps(box) or self.hides(box):
            return False
        self.floor_boxes.append(box)
        return True


def _draw_scene(rng, cams, person: _Person, states, feet, path: _Path) -> _Scene:
    """Room, wall decorations, countertop and floor clutter (see the module docstring)."""
    noise = _Noise(rng)
    pelvis = states[:, :2]
    corridor = np.concatenate([pelvis, feet[0][:, 0, :2], feet[0][:, 1, :2]])
    centre = pelvis.mean(axis=0)
    yaw = path.mid_heading + rng.uniform(-0.25, 0.25)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    # each wall 2.8-4.2 m beyond the walk, or just behind the cameras on its side
    cam_local = np.array([(c.center[:2] - centre) @ rot for c in cams])
    walk_local = (corridor - centre) @ rot
    hi = np.maximum(np.maximum(cam_local.max(axis=0), 0.0) + rng.uniform(0.8, 1.6, 2),
                    walk_local.max(axis=0) + rng.uniform(2.8, 4.2, 2))
    lo = np.minimum(np.minimum(cam_local.min(axis=0), 0.0) - rng.uniform(0.8, 1.6, 2),
                    walk_local.min(axis=0) - rng.uniform(2.8, 4.2, 2))
    half = np.array([*((hi - lo) / 2), rng.uniform(1.4, 1.7)])
    mid = centre + rot @ ((hi + lo) / 2)
    room = _Box(np.array([mid[0], mid[1], half[2]]), yaw, half, _room_material(rng, noise), inside=True)
    targets = _person_targets(person, states, feet)
    placer = _Placer(cams, room, corridor, targets)
    countertop = _place_countertop(rng, placer, noise, cams[0], corridor, path)
    top = countertop.corners()[1::2]
    grid = np.linspace(0.1, 0.9, 5)
    placer.targets = np.concatenate([targets, (top[0] + grid[:, None, None] * (top[2] - top[0])
                                               + grid[None, :, None] * (top[1] - top[0])).reshape(-1, 3)])
    boxes = [countertop]
    boxes += _wall_items(rng, placer, noise, room)
    boxes += _floor_clutter(rng, placer, noise, cams, corridor)
    return _Scene(room=room, boxes=boxes, countertop=countertop)


def _place_countertop(rng, placer: _Placer, noise: _Noise, side_cam, corridor, path: _Path) -> _Box:
    """A long countertop beyond the walk as the side camera sees it, parallel to the walk."""
    body = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.15), rng.uniform(0.78, 0.92)), 0, 1)
    top = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.3), rng.uniform(0.06, 0.14)), 0, 1)
    centre = corridor.mean(axis=0)
    away = centre - side_cam.center[:2]
    away /= np.linalg.norm(away)
    edge = np.max((corridor - centre) @ away)
    for attempt in range(400):
        reach = edge + rng.uniform(0.9, 1.9) + attempt * 0.005
        along = rng.uniform(-1.0, 1.0)
        pos = centre + reach * away + along * np.array([np.cos(path.mid_heading), np.sin(path.mid_heading)])
        half = np.array([rng.uniform(1.2, 1.9), 0.3, rng.uniform(0.43, 0.47)])
        box = _Box(np.array([pos[0], pos[1], half[2]]), path.mid_heading + rng.uniform(-0.1, 0.1), half,
                   _cabinet(body, top, noise, rng.uniform(0.45, 0.6)))
        if placer.accept(box):
            return box
    raise RuntimeError("no place for the countertop")


def _wall_items(rng, placer: _Placer, noise: _Noise, room: _Box) -> list:
    """Posters, whiteboards, doors, windows, bookcases and shelves along the four walls."""
    out = []
    wood = np.clip(_hsv(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6)), 0, 1)
    for wall in range(4):
        axis, sign = wall // 2, 1.0 if wall % 2 else -1.0
        along_axis = 1 - axis
        length = room.half[along_axis]
        cursor = -length + rng.uniform(0.2, 1.0)
        while True:
            kind = ("poster", "poster", "whiteboard", "door", "window", "bookcase", "shelf")[rng.integers(7)]
            width = {"poster": rng.uniform(0.5, 1.1), "whiteboard": rng.uniform(1.5, 2.4), "door": 0.9,
                     "window": rng.uniform(1.2, 2.0), "bookcase": rng.uniform(0.8, 1.6),
                     "shelf": rng.uniform(1.5, 3.0)}[kind]
            if cursor + width > length - 0.2:
                break
            mid = cursor + width / 2
            cursor += width + rng.uniform(0.3, 1.5)
            placed = []
            for depth, z0, height, span, shift, material in _wall_item(rng, kind, width, wood, noise):
                local = np.zeros(3)
                local[axis] = sign * (room.half[axis] - depth / 2)
                local[along_axis] = mid + shift
                half = np.zeros(3)
                half[axis], half[along_axis], half[2] = depth / 2, span / 2, height / 2
                centre = np.array([*(room.centre[:2] + room.rotation[:2, :2] @ local[:2]), z0 + height / 2])
                placed.append(_Box(centre, room.yaw, half, material(axis, -sign, half)))
            if kind in ("bookcase", "shelf"):
                if not placer.accept(placed[0], clearance=0.4):
                    continue
                if any(placer.hides(b) for b in placed[1:]):
                    placer.floor_boxes.pop()
                    continue
            elif any(placer.hides(b) for b in placed):
                continue
            out += placed
    return out


def _wall_item(rng, kind: str, width: float, wood, noise: _Noise):
    """The boxes of one wall item: (depth, bottom, height, width, shift along the wall, material factory).

    A material factory takes (wall axis, inward sign, half extents) and returns the
    box's material, so pictures land on the face looking into the room.
    """
    def picture(image, frame):
        def make(axis, inward, half):
            front = 2 * axis + (1 if inward > 0 else 0)
            return _picture(image, front, (2 * half[1 - axis], 2 * half[2]), frame)
        return make

    def flat(colour):
        return lambda axis, inward, half: _paint(colour, noise)

    if kind == "poster":
        height = width * rng.uniform(1.2, 1.5)
        return [(0.01, rng.uniform(1.5, 1.8) - height / 2, height, width, 0.0,
                 picture(_poster(rng, width, height), (0.9, 0.9, 0.9)))]
    if kind == "whiteboard":
        height = rng.uniform(1.0, 1.2)
        return [(0.03, 0.9, height, width, 0.0, picture(_whiteboard(rng, width, height), (0.55, 0.55, 0.57)))]
    if kind == "door":
        colour = np.clip(_hsv(rng.uniform(), rng.uniform(0.1, 0.5), rng.uniform(0.3, 0.8)), 0, 1)
        return [(0.04, 0.0, 2.05, width, 0.0, picture(_door(width, 2.05, colour), colour * 0.6))]
    if kind == "window":
        height = rng.uniform(1.0, 1.3)
        return [(0.02, rng.uniform(0.9, 1.1), height, width, 0.0,
                 picture(_window(rng, width, height), (0.9, 0.9, 0.88)))]
    if kind == "bookcase":
        height = rng.uniform(1.6, 2.1)
        return [(0.35, 0.0, height, width, 0.0, picture(_bookcase(rng, width, height, wood), wood))]
    z = rng.uniform(1.6, 2.0)
    items = [(0.25, z, 0.03, width, 0.0, flat(wood))]
    x = -width / 2 + rng.uniform(0.05, 0.3)
    while True:
        span = rng.uniform(0.1, 0.4)
        if x + span > width / 2 - 0.05:
            return items
        items.append((rng.uniform(0.1, 0.22), z + 0.03, rng.uniform(0.08, 0.3), span, x + span / 2,
                      flat(rng.uniform(0.1, 0.9, 3))))
        x += span + rng.uniform(0.02, 0.4)


def _floor_clutter(rng, placer: _Placer, noise: _Noise, cams, corridor) -> list:
    """Crates, cabinets, bins and a table, placed beyond the walk as some camera sees it."""
    out = []
    for _ in range(int(rng.integers(4, 8))):
        kind = ("crate", "crate", "cabinet", "bin", "table")[rng.integers(5)]
        for _attempt in range(60):
            cam = cams[rng.integers(len(cams))]
            at = corridor[rng.integers(len(corridor))]
            away = at - cam.center[:2]
            away /= np.linalg.norm(away)
            pos = at + away * rng.uniform(1.0, 4.0) + rng.normal(0, 0.5, 2)
            yaw = placer.room.yaw + (rng.uniform(-0.4, 0.4) if rng.uniform() < 0.5 else 0.0)
            boxes = _clutter_item(rng, kind, pos, yaw, noise)
            first = boxes[0]
            if placer.accept(first):
                if all(not placer.hides(b) for b in boxes[1:]):
                    out += boxes
                    break
                placer.floor_boxes.pop()
    return out


def _clutter_item(rng, kind: str, pos, yaw: float, noise: _Noise) -> list:
    """The boxes of one piece of clutter; the first is its whole footprint."""
    def box(centre_xy, z0, half, material):
        return _Box(np.array([centre_xy[0], centre_xy[1], z0 + half[2]]), yaw, np.asarray(half), material)

    if kind == "crate":
        half = rng.uniform([0.15, 0.15, 0.12], [0.35, 0.35, 0.3])
        colour = np.clip(_hsv(rng.uniform(0.07, 0.1), rng.uniform(0.35, 0.55), rng.uniform(0.45, 0.7)), 0, 1)
        boxes = [box(pos, 0.0, half, _crate(colour, noise, half))]
        if rng.uniform() < 0.5:
            h2 = half * rng.uniform(0.6, 0.9, 3)
            boxes.append(box(pos, 2 * half[2], h2, _crate(colour * 0.95, noise, h2)))
        return boxes
    if kind == "cabinet":
        half = np.array([rng.uniform(0.25, 0.45), rng.uniform(0.22, 0.3), rng.uniform(0.45, 0.7)])
        colour = np.clip(_hsv(rng.uniform(), rng.uniform(0.0, 0.4), rng.uniform(0.25, 0.85)), 0, 1)
        return [box(pos, 0.0, half, _cabinet(colour, colour * 0.9, noise, 2 * half[0] / 2))]
    if kind == "bin":
        half = np.array([0.18, 0.18, rng.uniform(0.22, 0.3)])
        return [box(pos, 0.0, half, _paint(rng.uniform(0.1, 0.8, 3), noise))]
    half = np.array([rng.uniform(0.5, 0.8), rng.uniform(0.35, 0.45), 0.02])
    height = rng.uniform(0.7, 0.76)
    wood = np.clip(_hsv(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.75)), 0, 1)
    c, s = np.cos(yaw), np.sin(yaw)
    boxes = [box(pos, height - 0.04, half, _paint(wood, noise, 0.05))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * (half[0] - 0.04), sy * (half[1] - 0.04)
            leg = pos + np.array([c * lx - s * ly, s * lx + c * ly])
            boxes.append(box(leg, 0.0, [0.02, 0.02, (height - 0.04) / 2], _paint((0.15, 0.15, 0.16), noise)))
    return boxes


# ----------------------------------------------------------------------------------
# rendering

def _cast(box: _Box, origin: np.ndarray, dirs: np.ndarray):
    """Ray parameter, face and face coordinates of rays origin + t dirs (3, N) against ``box``.

    Outside boxes give t = inf where missed; the room (``inside``) gives its exit face.
    Component-major arrays keep the three slab tests elementwise.
    """
    o = ((origin - box.centre) @ box.rotation).astype(np.float32)[:, None]
    d = box.rotation.T.astype(np.float32) @ dirs
    d[np.abs(d) < 1e-12] = 1e-12
    half = box.half.astype(np.float32)[:, None]
    t1, t2 = (-half - o) / d, (half - o) / d
    if box.inside:
        far = np.maximum(t1, t2)
        axis = far.argmin(axis=0)
        t = far.min(axis=0)
        sign = 1.0
    else:
        near = np.minimum(t1, t2)
        axis = near.argmax(axis=0)
        t = near.max(axis=0)
        t[(t > np.maximum(t1, t2).min(axis=0)) | (t <= 1e-6)] = np.inf
        sign = -1.0
    local = o + np.where(np.isfinite(t), t, 0.0) * d + half
    d_axis = np.where(axis == 0, d[0], np.where(axis == 1, d[1], d[2]))
    a = np.where(axis == 0, local[1], local[0])
    b = np.where(axis == 2, local[1], local[2])
    return t, 2 * axis + (sign * d_axis > 0), a, b


def _face_normals(box: _Box, face: np.ndarray) -> np.ndarray:
    n = np.zeros((face.size, 3))
    n[np.arange(face.size), face // 2] = np.where(face % 2 == 1, 1.0, -1.0)
    n = n @ box.rotation.T
    return -n if box.inside else n


def _fragments(xy: np.ndarray, tris: np.ndarray, width: int, height: int):
    """Pixel centres (integer coordinates) inside triangles: flat pixel index, triangle, barycentrics.

    Vectorised over all triangles: every triangle's bounding box is expanded into
    candidate pixels with ``np.repeat``, then tested with its edge functions.
    """
    p0, p1, p2 = xy[tris[:, 0]], xy[tris[:, 1]], xy[tris[:, 2]]
    lo = np.maximum(np.ceil(np.minimum(np.minimum(p0, p1), p2)), 0).astype(np.int64)
    hi = np.minimum(np.floor(np.maximum(np.maximum(p0, p1), p2)), [width - 1, height - 1]).astype(np.int64)
    size = hi - lo + 1
    e1, e2 = p1 - p0, p2 - p0
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    count = np.where((size > 0).all(axis=1) & (np.abs(det) > 1e-9), size[:, 0] * size[:, 1], 0)
    keep = np.nonzero(count)[0]
    count = count[keep]
    tri = np.repeat(keep, count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    w = np.repeat(size[keep, 0], count)
    px = np.repeat(lo[keep, 0], count) + offset % w
    py = np.repeat(lo[keep, 1], count) + offset // w
    dx, dy = px - p0[tri, 0], py - p0[tri, 1]
    inv = 1.0 / det[tri]
    beta = (dx * e2[tri, 1] - dy * e2[tri, 0]) * inv
    gamma = (dy * e1[tri, 0] - dx * e1[tri, 1]) * inv
    inside = (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1)
    return (py * width + px)[inside], tri[inside], beta[inside], gamma[inside]


def _nearest(pixels: np.ndarray, depth: np.ndarray, size: int) -> np.ndarray:
    """Indices of the nearest fragment of every covered pixel (the z-buffer)."""
    zbuf = np.full(size, np.inf)
    np.minimum.at(zbuf, pixels, depth)
    win = np.nonzero(depth <= zbuf[pixels])[0]
    owner = np.full(size, -1)
    owner[pixels[win]] = win
    return owner[owner >= 0]


def _oriented_face_normals(verts, normals, tris):
    n = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    sign = np.sign(np.sum(n * normals[tris].sum(axis=1), axis=1))
    return n * sign[:, None]


class _View:
    """One camera: its pinhole canvas, distortion map, scene render and sensor."""

    def __init__(self, cam: TsaiCamera, scene: _Scene, light: _Light, rng):
        self.cam = cam
        self.light = light
        k = cam.intrinsic_matrix()
        self.fx, self.fy, self.cx, self.cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
        # every output (distorted) pixel, back-projected in closed form onto the pinhole canvas
        u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
        x, y = cam.pixels_to_normalized(u, v)
        cu, cv_ = self.fx * x + self.cx, self.fy * y + self.cy
        self.ox, self.oy = int(np.floor(cu.min())) - 4, int(np.floor(cv_.min())) - 4
        self.w1, self.h1 = int(np.ceil(cu.max())) - self.ox + 5, int(np.ceil(cv_.max())) - self.oy + 5
        self.map_x = (cu - self.ox).astype(np.float32)
        self.map_y = (cv_ - self.oy).astype(np.float32)
        colour, depth, floor = self._scene(scene)
        self.depth = depth  # supersampled
        self.scene = cv2.resize(colour, (self.w1, self.h1), interpolation=cv2.INTER_AREA)
        self.floor = cv2.resize(floor.astype(np.float32), (self.w1, self.h1), interpolation=cv2.INTER_AREA)
        self.static = self._distort(self.scene)
        lz = light.direction[2]
        self.shadow = 0.7 * light.diffuse * lz / (light.ambient + light.diffuse * lz)
        # sensor: noise level, colour balance, vignetting
        self.noise = rng.uniform(2.0, 4.0)
        self.gain = rng.uniform(0.94, 1.06, 3).astype(np.float32)
        half_w, half_h = cam.width / 2, cam.height / 2
        r2 = ((u - half_w) ** 2 + (v - half_h) ** 2) / (half_w ** 2 + half_h ** 2)
        self.vignette = (1.0 - rng.uniform(0.05, 0.15) * r2).astype(np.float32)[..., None]

    def _pixels(self, verts: np.ndarray, scale: int):
        """Canvas coordinates (at ``scale`` x supersampling; pixel centres at integers) and depth."""
        pc = self.cam.to_camera(verts)
        z = pc[..., 2]
        x1 = self.fx * pc[..., 0] / z + self.cx - self.ox
        y1 = self.fy * pc[..., 1] / z + self.cy - self.oy
        return np.stack([scale * x1 + (scale - 1) / 2, scale * y1 + (scale - 1) / 2], axis=-1), z

    def _scene(self, scene: _Scene):
        """Ray-cast the scene into the supersampled canvas: colour, depth, floor flag.

        Rays are scaled to unit camera-frame z, so the ray parameter is the depth the
        person's z-buffer compares; each box is tested only inside its projected
        bounding rectangle.
        """
        ss = SUPERSAMPLE
        ws, hs = self.w1 * ss, self.h1 * ss
        x = ((np.arange(ws) + 0.5) / ss - 0.5 + self.ox - self.cx) / self.fx
        y = ((np.arange(hs) + 0.5) / ss - 0.5 + self.oy - self.cy) / self.fy
        cam_rays = np.empty((3, hs, ws), dtype=np.float32)
        cam_rays[0], cam_rays[1], cam_rays[2] = x[None, :], y[:, None], 1.0
        rays = (self.cam.rotation.T.astype(np.float32) @ cam_rays.reshape(3, -1)).reshape(3, hs, ws)
        origin = self.cam.center
        t, face, a, b = _cast(scene.room, origin, rays.reshape(3, -1))
        depth, face, a, b = (v.reshape(hs, ws) for v in (t, face, a, b))
        owner = np.full((hs, ws), -1)
        blocks = []
        for k, box in enumerate(scene.boxes):
            px, z = self._pixels(box.corners(), ss)
            if (z > 0.05).all():
                c0, r0 = np.maximum(np.floor(px.min(axis=0)).astype(int) - 1, 0)
                c1, r1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 2, [ws, hs])
            elif (z > 0.0).any():  # straddles the camera plane
                c0, r0, c1, r1 = 0, 0, ws, hs
            else:  # behind the camera
                c0, r0, c1, r1 = 0, 0, 0, 0
            block = (slice(r0, r1), slice(c0, c1))
            blocks.append(block)
            if r1 <= r0 or c1 <= c0:
                continue
            tb, fb, ab, bb = _cast(box, origin, rays[(slice(None),) + block].reshape(3, -1))
            shape = (r1 - r0, c1 - c0)
            tb, fb, ab, bb = (v.reshape(shape) for v in (tb, fb, ab, bb))
            closer = tb < depth[block]
            for full, part in ((depth, tb), (face, fb), (a, ab), (b, bb)):
                full[block][closer] = part[closer]
            owner[block][closer] = k
        colour = np.empty((hs, ws, 3), dtype=np.float32)
        for k, box in enumerate([scene.room] + scene.boxes):
            block = blocks[k - 1] if k else (slice(None), slice(None))
            on = owner[block] == k - 1
            if not on.any():
                continue
            f = face[block][on]
            albedo = box.material(f, a[block][on].astype(np.float64), b[block][on].astype(np.float64))
            colour[block][on] = albedo * self.light.shade(_face_normals(box, f))
        return colour, depth, (owner == -1) & (face == 4)

    def _distort(self, canvas: np.ndarray) -> np.ndarray:
        return cv2.remap(canvas, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def render(self, surf: _Surface, person: _Person):
        """The frame (H, W, 3 float RGB) and the person's silhouette (H, W bool)."""
        ss = SUPERSAMPLE
        verts, normals = surf.verts[0], surf.normals[0]
        canvas = self.scene.copy()
        self._cast_shadow(canvas, verts, normals, surf.tris)
        # visible triangles: geometric normal (oriented by the smooth normals) facing the camera
        fn = _oriented_face_normals(verts, normals, surf.tris)
        front = np.sum(fn * (self.cam.center - verts[surf.tris[:, 0]]), axis=1) > 0
        tris = surf.tris[front]
        xy, z = self._pixels(verts, ss)
        used = xy[np.unique(tris)]
        j0 = max((int(np.floor(used[:, 0].min())) // ss - 1) * ss, 0)
        i0 = max((int(np.floor(used[:, 1].min())) // ss - 1) * ss, 0)
        j1 = min((int(np.ceil(used[:, 0].max())) // ss + 2) * ss, self.w1 * ss)
        i1 = min((int(np.ceil(used[:, 1].max())) // ss + 2) * ss, self.h1 * ss)
        w, h = j1 - j0, i1 - i0
        pix, tri, beta, gamma = _fragments(xy - [j0, i0], tris, w, h)
        corner = tris[tri]
        alpha = 1.0 - beta - gamma
        frag_z = 1.0 / (alpha / z[corner[:, 0]] + beta / z[corner[:, 1]] + gamma / z[corner[:, 2]])
        sel = _nearest(pix, frag_z, w * h)
        sel = sel[frag_z[sel] < self.depth[i0:i1, j0:j1].ravel()[pix[sel]]]
        corner = corner[sel]
        wts = np.stack([alpha[sel], beta[sel], gamma[sel]], axis=1)[..., None]
        n = np.sum(normals[corner] * wts, axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        uv = np.sum(surf.uv[corner] * wts, axis=1)
        part = surf.part[corner[:, 0]]
        texel_x = uv[:, 0] * _TEX - 0.5
        texel_y = part * _TEX + np.clip(uv[:, 1], 0, 1) * (_TEX - 1)
        colour = _sample(person.atlas, texel_x, texel_y) * person.light.shade(n)
        patch = np.zeros((h * w, 3), dtype=np.float32)
        cover = np.zeros(h * w, dtype=np.float32)
        patch[pix[sel]] = colour
        cover[pix[sel]] = 1.0
        small = (w // ss, h // ss)
        patch = cv2.resize(patch.reshape(h, w, 3), small, interpolation=cv2.INTER_AREA)
        cover = cv2.resize(cover.reshape(h, w), small, interpolation=cv2.INTER_AREA)
        r, c = slice(i0 // ss, i1 // ss), slice(j0 // ss, j1 // ss)
        canvas[r, c] = canvas[r, c] * (1 - cover[..., None]) + patch
        mask = np.zeros((self.h1, self.w1), dtype=np.float32)
        mask[r, c] = cover
        return self._distort(canvas), self._distort(mask) > 0.5

    def _cast_shadow(self, canvas, verts, normals, tris):
        """Darken the floor under the body's shadow (projected along the light, softened)."""
        light = self.light.direction
        onto_floor = verts - (verts[:, 2] / light[2])[:, None] * light
        fn = _oriented_face_normals(verts, normals, tris)
        tris = tris[fn @ light > 0]
        xy, _ = self._pixels(onto_floor, 1)
        pad = 6
        j0 = max(int(np.floor(xy[:, 0].min())) - pad, 0)
        i0 = max(int(np.floor(xy[:, 1].min())) - pad, 0)
        j1 = min(int(np.ceil(xy[:, 0].max())) + pad, self.w1)
        i1 = min(int(np.ceil(xy[:, 1].max())) + pad, self.h1)
        if j1 <= j0 or i1 <= i0:
            return
        pix, _, _, _ = _fragments(xy - [j0, i0], tris, j1 - j0, i1 - i0)
        shade = np.zeros((i1 - i0) * (j1 - j0), dtype=np.float32)
        shade[pix] = 1.0
        shade = cv2.GaussianBlur(shade.reshape(i1 - i0, j1 - j0), (0, 0), 1.5)
        dim = 1.0 - self.shadow * shade * self.floor[i0:i1, j0:j1]
        canvas[i0:i1, j0:j1] *= dim[..., None]

    def expose(self, image: np.ndarray, rng) -> np.ndarray:
        """Optics and sensor: slight blur, vignetting, colour balance, gain flicker, noise; uint8 RGB."""
        out = cv2.GaussianBlur(image, (0, 0), 0.6) * self.vignette * (self.gain * (1 + rng.normal(0, 0.006)))
        out = out * 255.0 + rng.standard_normal(out.shape, dtype=np.float32) * self.noise
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _write_jpeg(path: Path, rgb: np.ndarray, quality: int) -> None:
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError(f"{path}: JPEG encoding failed")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.tobytes())


def _write_pbm(path: Path, mask: np.ndarray) -> None:
    """Binary PBM (P4): bit 1 is black, so the person (white) is written as 0."""
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = mask.shape
    path.write_bytes(f"P4\n{w} {h}\n".encode() + np.packbits(~mask, axis=1).tobytes())
