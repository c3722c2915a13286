# SPDX-License-Identifier: BSD-3-Clause
"""The person: body shape, clothing textures and the triangulated surface.

*Shape.*  Stature 1.55-1.95 m with a few per cent of variation in segment lengths,
girths and shoulder/hip breadth around :meth:`BodyShape.from_stature`.  The rendered
body is the ``full`` model's tapered elliptical cylinders plus geometry no tracker
model has - ellipsoid feet, hands and knee/elbow/shoulder caps, a neck - so the
images are never an exact instance of the model.  The head is the model's cylinder
from a fifth of its length up, its crown rounded off inside it (the ground-truth
head point is the crown's apex), above a narrower neck.

*Clothing.*  A short-sleeved shirt (stripes, plaid or a chest print), trousers with
side seams, a belt, shoes, skin and hair with a simple face; every texture is painted
in the surface's own (along, around) coordinates, so it moves with the limb (the
trackers match templates against the first frame).

*Light.*  Shading is Lambertian from one fixed directional light plus a
hemispherical ambient term (:class:`_Light`, shared with the scene); the body casts a
soft shadow on the floor (:mod:`.render`), as real people do for background
subtraction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import BodyModel, BodyShape, build_model
from .stress import NO_STRESS, Stress
from .texture import _hsv, _periodic_noise

# Feet, as fractions of stature: ellipsoid semi-axes (height, width, length), the
# centre's forward offset from the ankle, and the ankle's height above the sole.
_FOOT_SEMI = np.array([0.024, 0.030, 0.075])
_FOOT_FORWARD = 0.035
_FOOT_DROP = 0.040

_AROUND, _ALONG = 20, 10  # cylinder tessellation
_LON, _LAT = 16, 10  # ellipsoid tessellation
_TEX = 128  # texture size per body part (along x around)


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


# Girth factors of the ``build`` stress option per segment kind, in place of the drawn
# overall build (0.92-1.12): weight is gained and lost mostly on the trunk and thighs,
# least on the head.
BUILD_GIRTH = {
    "slim": {
        "torso": 0.80,
        "pelvis": 0.82,
        "thigh": 0.82,
        "upper_arm": 0.82,
        "calf": 0.86,
        "forearm": 0.88,
        "head": 0.97,
    },
    "heavy": {
        "torso": 1.30,
        "pelvis": 1.25,
        "thigh": 1.22,
        "upper_arm": 1.18,
        "calf": 1.12,
        "forearm": 1.10,
        "head": 1.05,
    },
}
_ELLIPTICAL = (
    0.5  # trunk depth / width of the ``elliptical_torso`` option (0.7 in BodyShape.from_stature)
)


def _draw_shape(rng, stress: Stress = NO_STRESS) -> BodyShape:
    """Average proportions varied by a few per cent, rescaled to the drawn stature.

    The stress options replace the drawn stature and overall build, and flatten the
    trunk; the draws are made all the same, so the rest of the stream does not move.
    """
    stature = rng.uniform(1.55, 1.95)
    if stress.stature is not None:
        stature = float(stress.stature)
    base = BodyShape.from_stature(stature)
    kinds = ("thigh", "calf", "upper_arm", "forearm", "torso", "head", "pelvis")
    length = {k: rng.normal(1.0, 0.03) for k in kinds}
    girth = {k: rng.normal(1.0, 0.06) for k in kinds}
    build = rng.uniform(0.92, 1.12)
    breadth = rng.normal(1.0, 0.04)
    drop = _FOOT_DROP * stature
    upright = sum(
        base.segments[n][0] * length[k]
        for n, k in (
            ("right_thigh", "thigh"),
            ("right_calf", "calf"),
            ("torso", "torso"),
            ("head", "head"),
        )
    )
    scale = (stature - drop) / upright
    segments = {}
    for name, (ln, r0, r1) in base.segments.items():
        kind = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
        g = girth[kind] * (build if stress.build is None else BUILD_GIRTH[stress.build][kind])
        segments[name] = (ln * length[kind] * scale, r0 * g, r1 * g)
    offsets = {}
    for name, off in base.offsets.items():
        off = off * np.array([1.0, breadth, length["torso"] * scale])
        offsets[name] = off
    if stress.elliptical_torso:
        for name in ("torso", "pelvis"):
            ln, r0, r1 = segments[name]
            segments[name] = (ln, _flattened(r0), _flattened(r1))
    if stress.build is not None or stress.elliptical_torso:
        _clear_trunk(segments, offsets, stature)
    return BodyShape(stature=stature, segments=segments, offsets=offsets)


def _flattened(radii: np.ndarray) -> np.ndarray:
    """Semi-axes (forward, left) of the same area with depth / width = _ELLIPTICAL."""
    area = radii[0] * radii[1]
    return np.array([np.sqrt(area * _ELLIPTICAL), np.sqrt(area / _ELLIPTICAL)])


def _clear_trunk(segments: dict, offsets: dict, stature: float) -> None:
    """Move shoulders and hips out where a wider trunk or thicker thighs would swallow the limbs.

    A shoulder joint stays at least 1.2 % of stature outside the torso's top half-width
    (the arm, abducted a few degrees, then clears the torso), a hip at least 0.3 %
    outside its thigh's radius (the thighs may touch, not cross).
    """
    top = segments["torso"][2][1]
    for side, sign in (("right", -1.0), ("left", 1.0)):
        shoulder = offsets[f"{side}_shoulder"].copy()
        shoulder[1] = sign * max(abs(shoulder[1]), top + 0.012 * stature)
        offsets[f"{side}_shoulder"] = shoulder
        hip = offsets[f"{side}_hip"].copy()
        hip[1] = sign * max(
            abs(hip[1]), float(np.max(segments[f"{side}_thigh"][1])) + 0.003 * stature
        )
        offsets[f"{side}_hip"] = hip


def _draw_person(rng, stress: Stress = NO_STRESS, seed: int = 0) -> _Person:
    """Shape, light, clothes and textures; ``seed`` only seeds the stress options' own streams."""
    shape = _draw_shape(rng, stress)
    model = build_model("full", shape, spine=False)  # the rendered torso is rigid
    elevation = rng.uniform(np.radians(50), np.radians(70))
    azimuth = rng.uniform(0, 2 * np.pi)
    light = _Light(
        direction=np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        ),
        colour=np.array([1.0, rng.uniform(0.95, 0.99), rng.uniform(0.88, 0.95)]),
        ambient=rng.uniform(0.55, 0.65),
        diffuse=rng.uniform(0.38, 0.48),
    )
    clothes = _draw_clothes(rng)
    tex = []
    for name, length, girth in _part_dimensions(model, shape):
        tex.append(_part_texture(rng, name, clothes, length, girth))
    if stress.same_colour:
        _same_colour(tex, clothes, stress.same_colour, stress.rng(seed, "same_colour"))
    return _Person(
        shape=shape, model=model, atlas=np.concatenate(tex, axis=0).astype(np.float32), light=light
    )


_PARTS = (
    "right_thigh",
    "right_calf",
    "left_thigh",
    "left_calf",
    "torso",
    "head",
    "right_upper_arm",
    "right_forearm",
    "left_upper_arm",
    "left_forearm",
    "neck",
    "right_hand",
    "left_hand",
    "right_foot",
    "left_foot",
    "right_knee",
    "left_knee",
    "right_elbow",
    "left_elbow",
    "right_shoulder",
    "left_shoulder",
)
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


def _draw_clothes(rng) -> dict:
    """Colours and patterns of one person's clothes, skin, hair and shoes."""
    hue = rng.uniform()
    shirt = _hsv(hue, rng.uniform(0.25, 0.75), rng.uniform(0.35, 0.85))
    second = _hsv(
        (hue + rng.uniform(0.3, 0.7)) % 1.0, rng.uniform(0.2, 0.8), rng.uniform(0.15, 0.95)
    )
    trousers = [
        (0.20, 0.26, 0.42),
        (0.55, 0.48, 0.35),
        (0.09, 0.09, 0.10),
        (0.35, 0.35, 0.37),
        (0.30, 0.32, 0.20),
        (0.10, 0.12, 0.25),
    ]
    skins = np.array([(0.87, 0.70, 0.60), (0.35, 0.23, 0.17)])
    hairs = [
        (0.05, 0.04, 0.04),
        (0.18, 0.11, 0.07),
        (0.35, 0.22, 0.12),
        (0.70, 0.58, 0.36),
        (0.55, 0.55, 0.55),
    ]
    shoes = [
        (0.06, 0.06, 0.06),
        (0.25, 0.15, 0.08),
        (0.85, 0.85, 0.83),
        (0.40, 0.40, 0.42),
        (0.15, 0.20, 0.45),
    ]

    def jitter(colour):
        return np.clip(np.asarray(colour) * rng.uniform(0.88, 1.12, 3), 0, 1)

    s = rng.uniform()
    return {
        "shirt": shirt,
        "shirt2": second,
        "pattern": ("stripes", "plaid", "print")[rng.integers(3)],
        "period": rng.uniform(0.03, 0.08),
        "duty": rng.uniform(0.3, 0.6),
        "trousers": jitter(trousers[rng.integers(len(trousers))]),
        "skin": jitter(skins[0] * (1 - s) + skins[1] * s),
        "hair": jitter(hairs[rng.integers(len(hairs))]),
        "shoes": jitter(shoes[rng.integers(len(shoes))]),
        "sole": jitter((0.8, 0.78, 0.72) if rng.uniform() < 0.5 else (0.12, 0.11, 0.1)),
        "belt": jitter((0.12, 0.08, 0.05)),
        "hem": rng.uniform(0.45, 0.85),
        "belt_at": rng.uniform(0.22, 0.30),
    }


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
        around = (
            np.minimum(np.abs(theta - np.pi / 2), np.abs(theta - 3 * np.pi / 2))
            * girth
            / (2 * np.pi)
        )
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
        belt = np.where(
            buckle[..., None], np.array([0.75, 0.70, 0.55]), fabric(clothes["belt"], 0.05)
        )
        return np.where(
            (v < lo)[..., None], trousers(), np.where((v < hi)[..., None], belt, shirt())
        )
    if kind == "foot":
        col = fabric(clothes["shoes"], 0.05)
        col = np.where((np.cos(theta) > 0.72)[..., None], clothes["sole"], col)
        laces = (np.cos(theta) < -0.8) & (v > 0.45) & (v < 0.75) & ((along / 0.012) % 1.0 < 0.4)
        return np.where(laces[..., None], np.clip(clothes["shoes"] * 0.6 + 0.3, 0, 1), col)
    return _head_texture(clothes, skin, fine, theta, v)


_LIMB_GROUPS = {
    "legs": ("thigh", "knee", "calf"),
    "arms": ("shoulder", "upper_arm", "elbow", "forearm"),
}


def _same_colour(tex: list, clothes: dict, groups, rng) -> None:
    """Restyle ``tex``: one plain fabric over each limb group in ``groups``.

    ``tex`` holds the textures in _PARTS order.

    Legs wear the trousers' colour, arms long sleeves of the shirt's main colour, with
    the same low-amplitude weave on every part of the group, no seams, cuffs or hems,
    so nothing but shading marks the knee or the elbow.
    """
    fine, coarse = _periodic_noise(rng, _TEX, _TEX, 0.8), _periodic_noise(rng, _TEX, _TEX, 5.0)
    weave = 1 + 0.06 * fine[..., None] + 0.06 * coarse[..., None]
    for group in ("legs", "arms"):
        if group not in groups:
            continue
        plain = (clothes["trousers"] if group == "legs" else clothes["shirt"]) * weave
        for i, name in enumerate(_PARTS):
            kind = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
            if kind in _LIMB_GROUPS[group]:
                tex[i] = plain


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
        prof, dprof = (
            np.sqrt(1 - x * x),
            np.where(t > 1 - dome, -x / np.sqrt(1 - x * x) / dome, 0.0),
        )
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
    dt = (
        d[:, None, None, :]
        + cos * e1 * dra[None, :, None, None]
        + sin * e2 * drb[None, :, None, None]
    )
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
    tris = [
        np.concatenate(
            [np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, c], -1).reshape(-1, 3)]
        )
    ]
    axis = d / np.linalg.norm(d, axis=-1, keepdims=True)
    base = nv
    u_mid = (theta[:-1] + theta[1:]) / (4 * np.pi)
    for row, sign in ((0, -1.0), (n_along, 1.0)):
        ring = side[:, row]  # (F, A+1, 3)
        centre = np.repeat(axis_pts[:, row : row + 1], _AROUND, axis=1)
        verts += [ring, centre]
        norms.append(np.broadcast_to(sign * axis[:, None, :], (f, 2 * _AROUND + 1, 3)))
        uv += [
            np.stack([theta / (2 * np.pi), np.full(_AROUND + 1, t[row])], axis=1),
            np.stack([u_mid, np.full(_AROUND, t[row])], axis=1),
        ]
        i = np.arange(_AROUND)
        tris.append(np.stack([base + _AROUND + 1 + i, base + i, base + i + 1], axis=1))
        base += 2 * _AROUND + 1
    return (
        np.concatenate(verts, axis=1),
        np.concatenate(norms, axis=1),
        np.concatenate(uv),
        np.concatenate(tris),
    )


def _ellipsoid(centre, axes, semi):
    """An ellipsoid with unit axes (F, 3, 3) (columns; the third is the polar axis).

    Texture u runs around the polar axis from the first axis, v from the -pole (0)
    to the +pole (1).
    """
    phi = np.linspace(np.pi, 0.0, _LAT + 1)
    theta = 2 * np.pi * np.arange(_LON + 1) / _LON
    ph, th = np.meshgrid(phi, theta, indexing="ij")
    s = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], axis=-1).reshape(
        -1, 3
    )
    verts = centre[:, None, :] + np.einsum("fij,vj->fvi", axes, s * semi)
    n = np.einsum("fij,vj->fvi", axes, s / semi)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    uv = np.stack([th.ravel() / (2 * np.pi), 1.0 - ph.ravel() / np.pi], axis=1)
    grid = np.arange(s.shape[0]).reshape(_LAT + 1, _LON + 1)
    a, b, c, e = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    tris = np.concatenate(
        [np.stack([a, b, e], -1).reshape(-1, 3), np.stack([a, e, c], -1).reshape(-1, 3)]
    )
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
            pieces.append(
                _tube(
                    g.start[:, i],
                    g.end[:, i],
                    g.cross1[:, i],
                    g.cross2[:, i],
                    g.radii0[i],
                    g.radii1[i],
                    t,
                    dome=_CROWN,
                )
            )
        elif name in li:
            i = li[name]
            pieces.append(
                _tube(
                    g.start[:, i],
                    g.end[:, i],
                    g.cross1[:, i],
                    g.cross2[:, i],
                    g.radii0[i],
                    g.radii1[i],
                    np.linspace(0, 1, _ALONG + 1),
                )
            )
        elif name == "neck":
            i = li["head"]
            end = g.start[:, i] + _NECK[0] * (g.end[:, i] - g.start[:, i])
            r = _NECK[1] * g.radii0[i]
            pieces.append(
                _tube(
                    g.start[:, i],
                    end,
                    g.cross1[:, i],
                    g.cross2[:, i],
                    r,
                    0.92 * r,
                    np.linspace(0, 1, _ALONG + 1),
                )
            )
        elif name.endswith("_hand"):
            i = li[name.replace("hand", "forearm")]
            axis = g.axis[:, i]
            semi = _hand_semi(shape.stature)
            frame = np.stack([g.cross1[:, i], g.cross2[:, i], axis], axis=2)
            pieces.append(_ellipsoid(g.end[:, i] + axis * 0.87 * semi[2], frame, semi))
        elif name.endswith("_foot"):
            k = 0 if name.startswith("right") else 1
            pieces.append(
                _ellipsoid(foot_centres[:, k], foot_axes[:, k], _FOOT_SEMI * shape.stature)
            )
        else:
            upper = {"knee": "thigh", "elbow": "upper_arm", "shoulder": "upper_arm"}[
                name.split("_", 1)[1]
            ]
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
    return _Surface(
        np.concatenate(verts, axis=1),
        np.concatenate(norms, axis=1),
        np.concatenate(uvs),
        np.concatenate(part),
        np.concatenate(tris),
    )


def _surface_chunks(person: _Person, states, feet, chunk: int = 40):
    centres, axes = feet
    for k in range(0, len(states), chunk):
        yield (
            k,
            _person_surface(
                person, states[k : k + chunk], centres[k : k + chunk], axes[k : k + chunk]
            ),
        )
