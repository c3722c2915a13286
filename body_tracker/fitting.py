# SPDX-License-Identifier: BSD-3-Clause
"""Fitting the body model to known joint positions (the initial pose).

The thesis initialises by hand (§4: "The initial body configuration was specified
manually").  Here the initial pose comes from the joint-positions CSV: limb lengths
and joint offsets are measured from the joints, radii are average proportions scaled
to the person's stature, and the pose is found by least squares over the model's
degrees of freedom.  Reduced models (1-DOF hips and shoulders) keep the abduction of
the initial pose as a static rest rotation, so that the fit at frame 0 is as close
as the model allows.
"""

from __future__ import annotations

import numpy as np

from .body import JOINT_NAMES, BodyModel, BodyShape, build_model, rotation_about
from .camera import angles_zyx
from .errors import InputError

_J = {name: i for i, name in enumerate(JOINT_NAMES)}
_LEGS = ("pelvis", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle")
_UPPER = ("thorax", "head")
_ARMS = (
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
)

# default segment lengths as fractions of stature, for the stature estimate
_FRACTIONS = {
    "thigh": 0.245,
    "calf": 0.246,
    "torso": 0.300,
    "head": 0.165,
    "upper_arm": 0.172,
    "forearm": 0.157,
}


def required_joints(model: str, torso: bool = True) -> tuple[str, ...]:
    if model == "single_limb":
        return ("right_knee", "right_ankle")
    if model == "lower_body":
        return _LEGS + (_UPPER if torso else ())
    return _LEGS + _UPPER + _ARMS


def _dist(j, a, b):
    return float(np.linalg.norm(j[_J[a]] - j[_J[b]]))


def _have(j, *names):
    return all(np.all(np.isfinite(j[_J[n]])) for n in names)


def root_frame(j: np.ndarray) -> np.ndarray:
    """Body axes (columns x forward, y left, z up) from the hips and the torso."""
    if _have(j, "right_hip", "left_hip"):
        y = j[_J["left_hip"]] - j[_J["right_hip"]]
    else:
        y = np.array([0.0, 1.0, 0.0])
    y = y / np.linalg.norm(y)
    up = (
        j[_J["thorax"]] - j[_J["pelvis"]]
        if _have(j, "thorax", "pelvis")
        else np.array([0.0, 0.0, 1.0])
    )
    z = up - (up @ y) * y
    z /= np.linalg.norm(z)
    return np.stack([np.cross(y, z), y, z], axis=1)


def shape_from_joints(j: np.ndarray, model: str = "walking") -> BodyShape:
    """Lengths and offsets measured from the joints; radii scaled by stature."""
    lengths = {}
    for side in ("right", "left"):
        pairs = {
            "thigh": ("hip", "knee"),
            "calf": ("knee", "ankle"),
            "upper_arm": ("shoulder", "elbow"),
            "forearm": ("elbow", "wrist"),
        }
        for seg, (a, b) in pairs.items():
            if _have(j, f"{side}_{a}", f"{side}_{b}"):
                lengths[f"{side}_{seg}"] = _dist(j, f"{side}_{a}", f"{side}_{b}")
    if _have(j, "pelvis", "thorax"):
        lengths["torso"] = _dist(j, "pelvis", "thorax")
    if _have(j, "thorax", "head"):
        lengths["head"] = _dist(j, "thorax", "head")
    measured = [
        (v, _FRACTIONS[k.split("_", 1)[1] if k.startswith(("right", "left")) else k])
        for k, v in lengths.items()
    ]
    if not measured:
        raise InputError("cannot measure any limb length from the initial joints")
    stature = sum(v for v, _ in measured) / sum(f for _, f in measured)
    shape = BodyShape.from_stature(stature)
    for name, length in lengths.items():
        _, r0, r1 = shape.segments[name]
        shape.segments[name] = (length, r0, r1)
    if model == "single_limb":
        return shape
    frame = root_frame(j)
    pelvis = j[_J["pelvis"]]
    if _have(j, "right_hip", "left_hip"):
        half = 0.5 * _dist(j, "right_hip", "left_hip")
        shape.offsets["right_hip"] = np.array([0.0, -half, 0.0])
        shape.offsets["left_hip"] = np.array([0.0, half, 0.0])
    if _have(j, "thorax", "pelvis"):
        d = frame.T @ (j[_J["thorax"]] - pelvis)
        shape.torso_direction = d / np.linalg.norm(d)
    for side in ("right", "left"):
        if _have(j, f"{side}_shoulder", "pelvis"):
            shape.offsets[f"{side}_shoulder"] = frame.T @ (j[_J[f"{side}_shoulder"]] - pelvis)
    return shape


def _rest_from_pose(model: BodyModel, state: np.ndarray) -> dict:
    """The rest rotations of the 1-DOF hips and shoulders.

    Static rotations that give 1-DOF hips and shoulders the abduction and twist
    of a full-model pose: the full joint rotation minus its flexion.
    """
    rest = {}
    for joint in model.joints:
        if joint.name.endswith(("_hip", "_shoulder")) and len(joint.axes) == 3:
            rem = joint.axes[1:]  # the first axis is the flexion
            r = np.eye(3)
            for axis, k in rem:
                r = r @ rotation_about(axis, state[k])
            rest[joint.name] = r
    return rest


def determined_dofs(model: BodyModel, known: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The degrees of freedom that the known joints determine.

    (D,) True for the degrees of freedom that move some known joint, at ``x0`` or at a
    bent pose near it (a twist that moves nothing while a limb is straight still counts).
    """
    eps = 1e-3
    probes = [x0, model.clip(x0 + np.where(model.is_angle, 0.3, 0.0))]
    moves = np.zeros(model.dim, bool)
    for x in probes:
        base = model.joint_positions(x[None])[0][known]
        moved = model.joint_positions(x[None] + eps * np.eye(model.dim))[:, known]
        moves |= np.abs(moved - base).max(axis=(1, 2)) > 1e-9
    return moves


def fit_pose(model: BodyModel, joints: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Least-squares state whose joints best match ``joints`` (15, 3; NaN = unknown).

    Degrees of freedom that move no known joint keep their value in ``x0`` (the neutral
    angle by default): optimised, they would only stall the solver on a flat residual.
    """
    known = model.known_joints() & np.all(np.isfinite(joints), axis=1)
    target = joints[known]
    x0 = model.neutral_state() if x0 is None else np.asarray(x0, float)
    x0 = np.clip(x0, model.low + 1e-6, model.high - 1e-6)
    free = determined_dofs(model, known, x0)
    if not free.any():
        return model.clip(x0)

    def residual(xf):
        x = x0.copy()
        x[free] = xf
        return (model.joint_positions(x[None])[0][known] - target).ravel()

    lo = np.where(np.isfinite(model.low), model.low, -np.inf)[free]
    hi = np.where(np.isfinite(model.high), model.high, np.inf)[free]
    from scipy.optimize import least_squares  # scipy's import is slow: only a fit needs it

    sol = least_squares(
        residual, x0[free], bounds=(lo, hi), x_scale=1.0, xtol=1e-10, ftol=1e-12, gtol=1e-12
    )
    x = x0.copy()
    x[free] = sol.x
    return model.clip(x)


def _initial_guess(model: BodyModel, j: np.ndarray) -> np.ndarray:
    x = model.neutral_state()
    if model.name == "single_limb":
        x[:3] = j[_J["right_knee"]]
        d = j[_J["right_ankle"]] - j[_J["right_knee"]]
        d /= np.linalg.norm(d)
        # Rz(yaw) Ry(pitch) (0, 0, -1) = d
        x[model.dof_index("pitch")] = np.arcsin(np.clip(-np.hypot(d[0], d[1]), -1, 1))
        x[model.dof_index("yaw")] = np.arctan2(d[1], d[0]) if np.hypot(d[0], d[1]) > 1e-9 else 0.0
        return x
    x[:3] = j[_J["pelvis"]]
    frame = root_frame(j)
    rx, ry, rz = angles_zyx(frame)
    x[model.dof_index("yaw")], x[model.dof_index("pitch")], x[model.dof_index("roll")] = rz, ry, rx
    return x


def fit_body(
    model_name: str,
    joints: np.ndarray,
    *,
    torso: bool = True,
    where: str = "initial pose",
    limits: str = "thesis",
    spine: bool = False,
):
    """(BodyModel, state) fitted to one row of the joints CSV.

    ``where`` names the source in error messages (e.g. "init.csv frame 0"); ``limits``
    the model's joint ranges (body.JOINT_LIMITS); ``spine`` the full model's spine.  The
    full-model fit that gives a 1-DOF model its hips' and shoulders' rest rotations keeps
    the thesis's wide ranges and a rigid torso.
    """
    joints = np.asarray(joints, dtype=float)
    missing = [n for n in required_joints(model_name, torso) if not _have(joints, n)]
    if missing:
        raise InputError(
            f"{where}: the {model_name} model needs joints that are missing: {', '.join(missing)}"
        )
    shape = shape_from_joints(joints, model_name)
    if model_name in ("walking",):
        full = build_model("full", shape, spine=False)  # a walking model's torso is rigid
        full_state = fit_pose(full, joints, _initial_guess(full, joints))
        shape.rest.update(_rest_from_pose(full, full_state))
    elif model_name == "lower_body":
        full = build_model("full", shape, spine=False)
        full_state = fit_pose(full, joints, _initial_guess(full, joints))
        rest = _rest_from_pose(full, full_state)
        shape.rest.update({k: v for k, v in rest.items() if k.endswith("_hip")})
    model = build_model(model_name, shape, torso=torso, limits=limits, spine=spine)
    state = fit_pose(model, joints, _initial_guess(model, joints))
    return model, state
