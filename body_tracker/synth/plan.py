# SPDX-License-Identifier: BSD-3-Clause
"""The sequence plan: person, gait, path, cameras and scene drawn from the seed, not yet imaged.

Everything follows from ``seed`` (numpy Generators only): :func:`plan_sequence` draws
from the first child of ``SeedSequence(seed)``, the sensor (:mod:`.io`) from the
second, so the same seed gives the same plan and byte-identical files.

*Cameras.*  Three Tsai cameras placed like MoBo's: roughly side-on, front-diagonal,
and a high rear-diagonal one that sees the motion mostly along its optical axis (the
thesis's camera 3), 4.2-6.8 m from the walk (6.5-7.5 m round a circle), 0.8-2.5 m
high, with focal length 6-12 mm chosen so the person is about 255-295 px tall at mid
distance, kappa1 of either sign giving 3-15 px of distortion at the image corners,
the principal point up to 10 px off centre, sx within 0.6 % of 1 and a small roll.
If any rendered vertex of any frame would come within 10 px of an image border, or
the person's height leaves 190-370 px, path and cameras are re-drawn
(deterministically, from the same stream).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import BodyModel, BodyShape
from ..calibration import Calibration
from ..camera import TsaiCamera, angles_zyx, look_at
from .gait import _draw_gait, _draw_path, _Path, _pelvis_height, _walk
from .person import _draw_person, _Person, _surface_chunks
from .scene import _draw_scene, _Scene, _stress_scene
from .stress import NO_STRESS, Stress

PIXEL_MM = 0.0098  # Tsai dx = dy = dpx = dpy: a 640-element, 6.3 mm wide sensor
VIEW_MARGIN = 10.0  # pixels between the person and every image border
HEIGHT_PX = (190.0, 370.0)  # allowed projected person heights
_ATTEMPTS = 200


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
    stress: Stress = NO_STRESS

    @property
    def joints(self) -> np.ndarray:
        return self.model.joint_positions(self.states)


def plan_sequence(
    frames: int = 60,
    seed: int = 1,
    cameras=("vr03_7", "vr05_7", "vr07_7"),
    width: int = 640,
    height: int = 486,
    fps: float = 30.0,
    stress: Stress | None = None,
) -> SequencePlan:
    """Draw the person, gait, path, cameras and scene of a sequence without rendering it.

    Deterministic in its arguments; :func:`synthesize` renders exactly this plan.
    ``stress`` (:mod:`.stress`) changes the person and the scene; InputError names an
    option that does not fit the sequence.
    """
    names = list(cameras)
    if frames < 1:
        raise ValueError("frames must be at least 1")
    if not names or len(set(names)) != len(names):
        raise ValueError(f"cameras must be distinct names, not {names}")
    stress = NO_STRESS if stress is None else stress
    stress.check(frames, names)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    person = _draw_person(rng, stress, seed)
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
    _stress_scene(scene, person, stress, seed, cams, states, feet)
    calibration = Calibration(world_frame="world", cameras={c.name: c for c in cams})
    return SequencePlan(
        seed=seed,
        fps=float(fps),
        width=width,
        height=height,
        shape=person.shape,
        model=person.model,
        states=states,
        feet=feet,
        calibration=calibration,
        speed=gait.speed,
        cadence=gait.cadence,
        person=person,
        scene=scene,
        stress=stress,
    )


def _draw_cameras(
    rng, names, path: _Path, walk: np.ndarray, stature: float, width: int, height: int
):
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
    ends = np.concatenate(
        [
            np.column_stack([walk, np.zeros(len(walk))]),
            np.column_stack([walk, np.full(len(walk), stature)]),
        ]
    )
    cams = []
    for k, name in enumerate(names):
        if k == 0:
            az, elev = h + side * (np.pi / 2 + rng.uniform(-0.2, 0.2)), rng.uniform(1.0, 1.8)
        elif k == 1:
            az, elev = h + rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 0.95), rng.uniform(0.8, 2.0)
        elif k == 2:
            az, elev = (
                h + rng.choice([-1.0, 1.0]) * (np.pi - rng.uniform(0.3, 0.7)),
                rng.uniform(1.9, 2.5),
            )
        else:
            az, elev = rng.uniform(0, 2 * np.pi), rng.uniform(0.8, 2.5)
        dist = rng.uniform(*distance)
        pos = np.array([centre[0] + dist * np.cos(az), centre[1] + dist * np.sin(az), elev])
        reach = np.linalg.norm(np.column_stack([walk, np.full(len(walk), 1.0)]) - pos, axis=1)
        f_px = rng.uniform(*size) * np.sqrt(reach.min() * reach.max()) / stature
        f_mm = float(np.clip(f_px * PIXEL_MM, 6.0, 12.0))
        cx, cy = width / 2 + rng.uniform(-10, 10), height / 2 + rng.uniform(-10, 10)
        fpx = f_mm / PIXEL_MM
        aim = (
            np.array(
                [width / 2 - cx + rng.uniform(-40, 40), height / 2 - cy + rng.uniform(-25, 25)]
            )
            / fpx
        )
        target = np.array([*centre, stature / 2])
        for _ in range(4):
            rot, _ = look_at(pos, target)
            pc = (ends - pos) @ rot.T
            xy = pc[:, :2] / pc[:, 2:]
            offset = (xy.min(axis=0) + xy.max(axis=0)) / 2 - aim
            target = target + np.linalg.norm(target - pos) * (
                offset[0] * rot[0] + offset[1] * rot[1]
            )
        roll = rng.uniform(-0.035, 0.035)
        spin = np.array(
            [
                [np.cos(roll), -np.sin(roll), 0.0],
                [np.sin(roll), np.cos(roll), 0.0],
                [0.0, 0.0, 1.0],
            ]
        )
        rot = spin @ rot
        trans = -rot @ pos
        r_mm = corner_px * PIXEL_MM
        kappa = (
            rng.choice([-1.0, 1.0])
            * np.exp(rng.uniform(np.log(3.0), np.log(15.0)))
            / (corner_px * r_mm**2)
        )
        rx, ry, rz = angles_zyx(rot)
        cams.append(
            TsaiCamera(
                name,
                width,
                height,
                ncx=float(width),
                nfx=float(width),
                dx=PIXEL_MM,
                dy=PIXEL_MM,
                dpx=PIXEL_MM,
                dpy=PIXEL_MM,
                cx=cx,
                cy=cy,
                sx=1.0 + rng.uniform(-0.006, 0.006),
                f=f_mm,
                kappa1=float(kappa),
                tx=trans[0] * 1000,
                ty=trans[1] * 1000,
                tz=trans[2] * 1000,
                rx=rx,
                ry=ry,
                rz=rz,
            )
        )
    return cams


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
                if (
                    (lo.min(axis=0) < VIEW_MARGIN).any()
                    or hi[:, 0].max() > width - 1 - VIEW_MARGIN
                    or hi[:, 1].max() > height - 1 - VIEW_MARGIN
                ):
                    return False
                tall = hi[:, 1] - lo[:, 1]
                if tall.min() < HEIGHT_PX[0] or tall.max() > HEIGHT_PX[1]:
                    return False
    return True
