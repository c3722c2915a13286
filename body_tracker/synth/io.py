# SPDX-License-Identifier: BSD-3-Clause
"""Writing a rendered plan as a MoBo directory: :func:`synthesize`.

:func:`synthesize` writes a complete MoBo directory (docs/formats.md §1), a
Tsai calibration file (§2) and the ground-truth joints (§3): background images first,
then every frame of every camera, each exposed with fresh sensor noise from the
sensor stream (the second child of ``SeedSequence(seed)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..body import BodyShape
from ..calibration import Calibration, save_calibration
from ..joints import write_joints
from ..mobo import background_path, frame_path, silhouette_path
from .person import _person_surface
from .plan import plan_sequence
from .render import _View
from .stress import NO_STRESS, Stress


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
    # build_model("full", shape, spine=False) reproduces the rendered limbs and joints
    shape: BodyShape
    speed: float  # mean walking speed, m/s
    cadence: float  # steps per minute
    states: np.ndarray  # (frames, D) ``full`` model states that were rendered
    joints: np.ndarray  # (frames, 15, 3) ground truth, as in truth_path
    calibration: Calibration
    countertop: np.ndarray  # (8, 3) corners of the countertop box, index = 4ix + 2iy + iz
    person_height_px: dict  # camera -> median projected height of the person
    stress: Stress = NO_STRESS  # the stress options it was rendered with
    occluder: np.ndarray | None = None  # (8, 3) corners of the stress option's pole, as countertop


def synthesize(
    out_dir,
    frames: int = 60,
    seed: int = 1,
    subject: str = "04002",
    walk: str = "slowWalk",
    cameras=("vr03_7", "vr05_7", "vr07_7"),
    width: int = 640,
    height: int = 486,
    fps: float = 30.0,
    backgrounds: int = 3,
    silhouettes: bool = True,
    jpeg_quality: int = 90,
    stress: Stress | None = None,
) -> SynthResult:
    """Render a synthetic MoBo sequence into ``out_dir`` (see the module docstring).

    ``stress`` (:mod:`.stress`) renders a scene the tracker was not tuned for; None or
    the default :class:`Stress` gives the plain sequence.
    """
    if backgrounds < 1:
        raise ValueError("backgrounds must be at least 1")
    root = Path(out_dir)
    plan = plan_sequence(
        frames=frames,
        seed=seed,
        cameras=cameras,
        width=width,
        height=height,
        fps=fps,
        stress=stress,
    )
    sensor_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    views = [
        _View(cam, plan.scene, plan.person.light, sensor_rng)
        for cam in plan.calibration.cameras.values()
    ]

    for view in views:
        for k in range(backgrounds):
            path = background_path(root, subject, view.cam.name, k)
            _write_jpeg(path, view.expose(view.static, sensor_rng), jpeg_quality)

    heights: dict[str, list[float]] = {v.cam.name: [] for v in views}
    centres, axes = plan.feet
    for k in range(frames):
        surface = _person_surface(
            plan.person, plan.states[k : k + 1], centres[k : k + 1], axes[k : k + 1]
        )
        for view in views:
            image, mask = view.render(surface, plan.person)
            exposure = plan.stress.exposure(k, frames) if plan.stress.lighting else None
            _write_jpeg(
                frame_path(root, subject, walk, view.cam.name, k),
                view.expose(image, sensor_rng, exposure),
                jpeg_quality,
            )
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
        root=root,
        subject=subject,
        walk=walk,
        cameras=list(plan.calibration.cameras),
        frames=frames,
        fps=fps,
        seed=seed,
        calibration_path=calibration_path,
        truth_path=truth_path,
        stature=plan.shape.stature,
        shape=plan.shape,
        speed=plan.speed,
        cadence=plan.cadence,
        states=plan.states,
        joints=joints,
        calibration=plan.calibration,
        countertop=plan.scene.countertop.corners(),
        person_height_px={name: float(np.median(h)) for name, h in heights.items()},
        stress=plan.stress,
        occluder=None if plan.scene.occluder is None else plan.scene.occluder.corners(),
    )


def _write_jpeg(path: Path, rgb: np.ndarray, quality: int) -> None:
    ok, data = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    )
    if not ok:
        raise RuntimeError(f"{path}: JPEG encoding failed")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.tobytes())


def _write_pbm(path: Path, mask: np.ndarray) -> None:
    """Binary PBM (P4): bit 1 is black, so the person (white) is written as 0."""
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = mask.shape
    path.write_bytes(f"P4\n{w} {h}\n".encode() + np.packbits(~mask, axis=1).tobytes())
