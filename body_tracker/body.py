# SPDX-License-Identifier: BSD-3-Clause
"""The body model (thesis §1.2, Table 1.1).

A hierarchy of joints, each parameterised by Euler-angle rotations, carries tapered
cylinders ("limbs") whose cross-sections are scaled independently along two axes.
Every joint may sit at a static offset from its parent (the hips beside the pelvis,
the shoulders beside the top of the torso).

Frames: the world is the calibration's frame (metres, z up).  The body frame at the
root (pelvis) has x forward, y to the person's left, z up, so a state of all zeros
is a person standing upright at the world origin facing +x.

Four models share one set of joints and limbs:

- ``walking``: the 16-DOF model of Table 1.1 (world position 3, world rotation 3,
  1-DOF hips, knees, shoulders and elbows, 2-DOF neck), ten limbs.
- ``lower_body``: pelvis, thighs and calves, with the torso and head by default
  (§4.5.1 "tracking modulo arms": the head stops the legs creeping up the body);
  ``torso=False`` gives the legs alone with a pelvis block.
- ``single_limb``: one calf whose root is the knee (§4.1).
- ``full``: 3-DOF hips and shoulders for motion other than walking, a foot with
  a 1-DOF ankle on each calf (:func:`foot_segment`): the foot's pixels are then the
  model's, not clutter that pulls the calf's far end; and, with ``spine=True`` (the
  setting ``spine``, on by default; ``build_model``'s own default is the thesis's
  rigid torso, which the synthetic renderer draws), a 2-DOF spine halfway up the torso
  (:data:`SPINE_AT`), so that the chest (the torso's upper half, with the neck and the
  shoulders) bends forward, back and sideways over the lower half, as a person does who
  reaches, leans or balances on one leg (a rigid torso then stays too upright, and the
  neck, head and shoulders miss the lean).  In the likelihood the two trunk halves
  share the rigid torso's weight (:attr:`Limb.share`).

Forward kinematics is vectorised over particles: every function takes states of
shape (N, D) and loops only over the (few) joints.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

# The 15 joints of the joint-positions CSV (docs/formats.md §3), in order.
JOINT_NAMES = (
    "pelvis",
    "thorax",
    "head",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
)

MODEL_NAMES = ("walking", "lower_body", "single_limb", "full")

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])

# Static limb weights of Table 3.1 before normalisation.  The thesis's table lost
# its numbers in print; they are recovered exactly from Tables 3.2 and 3.3, whose
# per-camera ratio merged/view-dependent is the same for all three cameras:
# thigh 3, calf 10, torso 0.5, upper arm 0.5, forearm 15, head 19 (normalised to
# sum 10 these give 0.392, 1.307, 0.065, 0.065, 1.961, 2.484).  (In the text as we
# have it, Table 3.2's head entries of cameras 1 and 2 are swapped and its L. Forearm
# row is lost; with the head values exchanged every camera gives the same ratios.)  The
# pelvis block of the legs-only model has no thesis value; it gets the torso's.
STATIC_WEIGHTS = {
    "torso": 0.5,
    "pelvis": 0.5,
    "head": 19.0,
    "thigh": 3.0,
    "calf": 10.0,
    "upper_arm": 0.5,
    "forearm": 15.0,
    "foot": 10.0,  # no thesis value: the calf's, the other extremity of the leg
}

# The foot, as fractions of stature (Winter's anthropometry: foot length 0.152, ankle
# height 0.039, foot breadth 0.055; the heel a quarter of the foot behind the ankle).
FOOT_LENGTH = 0.152
ANKLE_HEIGHT = 0.039
FOOT_BREADTH = 0.055
HEEL_BACK = 0.035  # heel behind the ankle
TOE_HEIGHT = 0.020  # height of the foot at the toes


@dataclass(frozen=True)
class Dof:
    """One degree of freedom: a position in metres or an angle in radians."""

    name: str
    kind: str  # "position" or "angle"
    low: float = -np.inf
    high: float = np.inf

    @property
    def wraps(self) -> bool:
        """An angle without limits (the world yaw) lives on the circle."""
        return self.kind == "angle" and not (np.isfinite(self.low) and np.isfinite(self.high))


@dataclass(frozen=True)
class Joint:
    name: str
    parent: int  # index into BodyModel.joints, -1 for the root
    offset: np.ndarray  # static translation from the parent joint, parent frame
    axes: tuple  # ((unit axis in the joint frame, dof index), ...): R = R1 R2 ...
    rest: np.ndarray  # static rotation applied after the Euler rotations
    translation: tuple | None = None  # (dof x, dof y, dof z) for the root


@dataclass(frozen=True)
class Limb:
    name: str
    kind: str  # key into STATIC_WEIGHTS
    joint: int
    direction: np.ndarray  # unit vector in the joint frame, joint towards far end
    length: float
    radii0: np.ndarray  # (2,) semi-axes at the joint end along cross1, cross2
    radii1: np.ndarray  # (2,) semi-axes at the far end
    cross1: np.ndarray  # unit cross-section axis in the joint frame, orthogonal to direction
    # Where along its segment the limb's cylinder lies (fractions of ``length``) and
    # how much its far radii shrink there; the whole segment for every limb but the head.
    extent: tuple = (0.0, 1.0)
    far_scale: float = 1.0
    # The share of its body part the limb stands for in the likelihood: 1 but for the
    # spine's two trunk halves, which together weigh what the rigid torso weighs.
    share: float = 1.0

    @property
    def static_weight(self) -> float:
        return STATIC_WEIGHTS[self.kind] * self.share


@dataclass
class LimbGeometry:
    """Every limb of every particle in the world frame."""

    start: np.ndarray  # (N, L, 3) joint end of the axis
    end: np.ndarray  # (N, L, 3) far end of the axis
    cross1: np.ndarray  # (N, L, 3) unit cross-section axes
    cross2: np.ndarray  # (N, L, 3)
    radii0: np.ndarray  # (L, 2)
    radii1: np.ndarray  # (L, 2)

    @property
    def axis(self) -> np.ndarray:
        d = self.end - self.start
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass
class BodyShape:
    """The static part of a body: lengths, radii, offsets and rest rotations.

    ``segments`` maps a limb name to (length, radii at the joint end, radii at the
    far end); ``offsets`` maps a joint name to its translation in the parent frame;
    ``rest`` maps a joint name to a static rotation (3x3) after its Euler angles;
    ``torso_direction`` is the unit torso axis in the root frame.
    """

    stature: float
    segments: dict = field(default_factory=dict)
    offsets: dict = field(default_factory=dict)
    rest: dict = field(default_factory=dict)
    torso_direction: np.ndarray = field(default_factory=lambda: _Z.copy())

    @classmethod
    def from_stature(cls, stature: float = 1.75) -> "BodyShape":
        """Average proportions (Winter's anthropometric fractions of stature)."""
        h = float(stature)
        seg = {}
        for side in ("right", "left"):
            seg[f"{side}_thigh"] = (
                0.245 * h,
                np.array([0.046, 0.046]) * h,
                np.array([0.030, 0.030]) * h,
            )
            seg[f"{side}_calf"] = (
                0.246 * h,
                np.array([0.032, 0.032]) * h,
                np.array([0.021, 0.021]) * h,
            )
            seg[f"{side}_upper_arm"] = (
                0.172 * h,
                np.array([0.026, 0.026]) * h,
                np.array([0.020, 0.020]) * h,
            )
            seg[f"{side}_forearm"] = (
                0.157 * h,
                np.array([0.020, 0.020]) * h,
                np.array([0.015, 0.015]) * h,
            )
        # torso: semi-axes along (forward, left); wider than deep
        seg["torso"] = (0.300 * h, np.array([0.062, 0.088]) * h, np.array([0.066, 0.090]) * h)
        seg["head"] = (0.165 * h, np.array([0.046, 0.040]) * h, np.array([0.052, 0.046]) * h)
        seg["pelvis"] = (0.090 * h, np.array([0.062, 0.088]) * h, np.array([0.062, 0.088]) * h)
        offsets = {
            "right_hip": np.array([0.0, -0.052, 0.0]) * h,
            "left_hip": np.array([0.0, 0.052, 0.0]) * h,
            "right_shoulder": np.array([0.0, -0.112, 0.275]) * h,
            "left_shoulder": np.array([0.0, 0.112, 0.275]) * h,
        }
        return cls(stature=h, segments=seg, offsets=offsets)


def foot_segment(stature: float) -> tuple:
    """The foot of a standing person: (heel offset, length, radii at the heel, radii at the toes).

    The foot is a tapered cylinder whose axis runs from the heel, half the ankle's height
    above the sole, to the toes, half the toes' height above it, so that its lower edge,
    the sole, is flat at the ankle's height below the ankle with the calf upright.  The
    heel offset is from the ankle in the calf's frame (x forward, z along the calf
    upwards); radii are (across, up), the cylinder's cross1 (the body's left) and cross2.
    """
    h = float(stature)
    heel = np.array([-HEEL_BACK, 0.0, -0.5 * ANKLE_HEIGHT]) * h
    toe = np.array([FOOT_LENGTH - HEEL_BACK, 0.0, -ANKLE_HEIGHT + 0.5 * TOE_HEIGHT]) * h
    radii0 = np.array([0.36 * FOOT_BREADTH, 0.5 * ANKLE_HEIGHT]) * h
    radii1 = np.array([0.5 * FOOT_BREADTH, 0.5 * TOE_HEIGHT]) * h
    return heel, toe - heel, radii0, radii1


def rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a fixed unit ``axis`` by ``angle`` (...)."""
    angle = np.asarray(angle, dtype=float)
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def euler_zyx(yaw, pitch, roll) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), vectorised."""
    return rotation_about(_Z, yaw) @ rotation_about(_Y, pitch) @ rotation_about(_X, roll)


def _cross_axis(direction: np.ndarray) -> np.ndarray:
    """A unit vector orthogonal to ``direction``: the body's forward axis where possible."""
    ref = _X if abs(direction @ _X) < 0.9 else _Y
    c = ref - (ref @ direction) * direction
    return c / np.linalg.norm(c)


class BodyModel:
    """Joints, limbs and degrees of freedom of one model, with vectorised kinematics."""

    def __init__(self, name: str, dofs, joints, limbs, keypoints, shape: BodyShape):
        self.name = name
        self.dofs = tuple(dofs)
        self.joints = tuple(joints)
        self.limbs = tuple(limbs)
        # keypoints: JOINT_NAMES entry -> (joint index, local point) ; absent = unknown
        self.keypoints = dict(keypoints)
        self.shape = shape
        self.dof_names = tuple(d.name for d in self.dofs)
        self.dim = len(self.dofs)
        self.low = np.array([d.low for d in self.dofs])
        self.high = np.array([d.high for d in self.dofs])
        self.is_angle = np.array([d.kind == "angle" for d in self.dofs])
        self.wraps = np.array([d.wraps for d in self.dofs])
        self.limb_names = tuple(lb.name for lb in self.limbs)
        self.static_weights = np.array([lb.static_weight for lb in self.limbs])
        self.shares = np.array([lb.share for lb in self.limbs])
        self._radii0 = np.array([lb.radii0 for lb in self.limbs])
        self._radii1 = np.array([lb.radii1 for lb in self.limbs])
        ext = np.array([lb.extent for lb in self.limbs], dtype=float).reshape(-1, 2)
        self._extent_ends = (np.ascontiguousarray(ext[:, 0]), np.ascontiguousarray(ext[:, 1]))
        self._whole_extent = (np.zeros(len(self.limbs)), np.ones(len(self.limbs)))
        r0, r1 = self._radii0, self._radii1
        self._cyl_radii0 = r0 + ext[:, :1] * (r1 - r0)
        self._cyl_radii1 = (r0 + ext[:, 1:] * (r1 - r0)) * np.array(
            [[lb.far_scale] for lb in self.limbs]
        )
        self._chain_arrays: tuple | None = None
        self._frames: tuple | None = None

    @property
    def has_spine(self) -> bool:
        """The full model's spine joint (build_model's ``spine``)."""
        return any(j.name == "spine" for j in self.joints)

    def __repr__(self) -> str:
        return f"BodyModel({self.name!r}, dof={self.dim}, limbs={len(self.limbs)})"

    def dof_index(self, name: str) -> int:
        return self.dof_names.index(name)

    # -- kinematics -------------------------------------------------------------
    def forward(self, states: np.ndarray):
        """World rotation (N, J, 3, 3) and origin (N, J, 3) of every joint.

        Joint j turns by R = R_1 R_2 ... rest (R_a about its a-th axis by that axis's
        dof); a root sits at its translation dofs plus its offset, a child at its parent's
        origin plus the parent's rotation of its offset.  Computed by
        kernels.forward_kinematics (test/reference.py holds the same in numpy).
        """
        from .kernels import forward_kinematics

        states = np.ascontiguousarray(np.atleast_2d(np.asarray(states, dtype=float)))
        return forward_kinematics(states, *self._chain)

    @property
    def _chain(self) -> tuple:
        """The joints as arrays for kernels.forward_kinematics (built once)."""
        if self._chain_arrays is None:
            joints = self.joints
            n_j = len(joints)
            most = max((len(j.axes) for j in joints), default=0)
            n_axes = np.array([len(j.axes) for j in joints], np.int64)
            axis = np.zeros((n_j, max(most, 1), 3))
            axis_dof = np.zeros((n_j, max(most, 1)), np.int64)
            for i, joint in enumerate(joints):
                for a, (ax, k) in enumerate(joint.axes):
                    axis[i, a] = ax
                    axis_dof[i, a] = k
            translation = np.full((n_j, 3), -1, np.int64)
            for i, joint in enumerate(joints):
                if joint.translation is not None:
                    translation[i] = joint.translation
            self._chain_arrays = (
                np.array([j.parent for j in joints], np.int64),
                n_axes,
                axis,
                axis_dof,
                np.ascontiguousarray([j.rest for j in joints], dtype=float),
                translation,
                np.ascontiguousarray([j.offset for j in joints], dtype=float),
            )
        return self._chain_arrays

    def limb_geometry(self, states: np.ndarray, *, whole: bool = False) -> LimbGeometry:
        """The limbs' tapered cylinders, as the measurements see them.

        ``whole``: each limb's whole segment, joint to far end, with the radii given
        at its ends, ignoring a limb's ``extent`` (the synthetic renderer draws the
        neck and the crown on the head's segment itself).
        """
        from .kernels import limb_axes

        rot, pos = self.forward(states)
        idx, frame = self._limb_frames
        if whole:
            ext0, ext1 = self._whole_extent
            radii0, radii1 = self._radii0, self._radii1
        else:
            ext0, ext1 = self._extent_ends
            radii0, radii1 = self._cyl_radii0, self._cyl_radii1
        # the limbs' axis ends and cross-section axes in the world, (N, L, 3) each
        start, end, cross1, cross2 = limb_axes(rot, pos, idx, frame, ext0, ext1)
        return LimbGeometry(
            start=start, end=end, cross1=cross1, cross2=cross2, radii0=radii0, radii1=radii1
        )

    @property
    def _limb_frames(self) -> tuple:
        """Each limb's joint index and its (axis x length, cross1, cross2) in the joint's frame.

        Shape (L, 3, 3).
        """
        if self._frames is None:
            frame = np.array(
                [
                    [lb.direction * lb.length, lb.cross1, np.cross(lb.direction, lb.cross1)]
                    for lb in self.limbs
                ],
                dtype=float,
            ).reshape(len(self.limbs), 3, 3)
            self._frames = (np.array([lb.joint for lb in self.limbs], np.int64), frame)
        return self._frames

    def joint_positions(self, states: np.ndarray) -> np.ndarray:
        """The 15 CSV joints (N, 15, 3) in metres; NaN where the model has no such joint."""
        rot, pos = self.forward(states)
        out = np.full((rot.shape[0], len(JOINT_NAMES), 3), np.nan)
        for i, name in enumerate(JOINT_NAMES):
            if name in self.keypoints:
                j, local = self.keypoints[name]
                out[:, i] = pos[:, j] + rot[:, j] @ local
        return out

    def known_joints(self) -> np.ndarray:
        """Boolean mask over JOINT_NAMES: which joints this model estimates."""
        return np.array([n in self.keypoints for n in JOINT_NAMES])

    # -- limits -----------------------------------------------------------------
    def clip(self, states: np.ndarray) -> np.ndarray:
        """Reflect states off the joint limits (then clip), wrap unlimited angles."""
        s = np.array(states, dtype=float, copy=True)
        lo, hi = self.low, self.high
        finite = np.isfinite(lo) & np.isfinite(hi)
        if finite.any():
            v = s[..., finite]
            a, b = lo[finite], hi[finite]
            v = np.where(v < a, 2 * a - v, v)
            v = np.where(v > b, 2 * b - v, v)
            s[..., finite] = np.clip(v, a, b)
        if self.wraps.any():
            s[..., self.wraps] = wrap_angle(s[..., self.wraps])
        return s

    def neutral_state(self) -> np.ndarray:
        """Standing upright at the origin with the hips at their rest height."""
        s = np.zeros(self.dim)
        if "z" in self.dof_names:
            leg = self.shape.segments["right_thigh"][0] + self.shape.segments["right_calf"][0]
            s[self.dof_index("z")] = leg + ANKLE_HEIGHT * self.shape.stature
        return self.clip(s)


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ----------------------------------------------------------------------------------
# model construction

JOINT_LIMITS = ("anatomical", "thesis")

# The thesis's ranges (and pitch, roll of the root within +-pi/2): wide enough for any
# motion, so nothing but the image stops a leg folding as no knee can.
_LIMITS = {
    "pitch": (-np.pi / 2, np.pi / 2),
    "roll": (-np.pi / 2, np.pi / 2),
    "hip_flexion": (-0.8, 1.8),
    "hip_abduction": (-0.5, 0.9),
    "hip_rotation": (-0.8, 0.8),
    "knee_flexion": (-0.05, 2.5),
    "shoulder_flexion": (-1.6, 2.8),
    "shoulder_abduction": (-0.3, 2.8),
    "shoulder_rotation": (-1.2, 1.2),
    "elbow_flexion": (-0.05, 2.6),
    "neck_flexion": (-0.7, 0.9),
    "neck_lateral": (-0.6, 0.6),
    # the thesis's model has no feet: the clinical range (dorsiflexion 20 deg, plantar
    # flexion 50 deg), a little wider
    "ankle_flexion": (-0.9, 0.5),
    # nor a spine: the thoracolumbar spine's clinical range (flexion 80 deg, extension
    # 25 deg, lateral bend 35 deg each way), a little wider
    "spine_flexion": (-0.5, 1.4),
    "spine_lateral": (-0.7, 0.7),
}

# Ranges a person obeys.  ``full`` (any motion): the active ranges of motion of the
# clinical literature (e.g. AAOS tables: hip extension 30 deg, knee 135, elbow 145),
# a little wider, and never wider than the thesis's.  The gait models (``walking``,
# ``lower_body``) are for walking, whose joints stay far inside those (Perry's gait
# data: hip -20..+35 deg, knee 0..70 deg, arm swing +-30 deg, elbow 10..45 deg, the
# trunk within a few degrees of upright): their ranges keep about twice that margin, so
# a knee cannot fold up behind its thigh where one fabric hides the knee (knee 1.6 rad
# instead of 2.5) and the body cannot tip over.
_ANATOMICAL = {
    "full": dict(
        _LIMITS,
        hip_flexion=(-0.5, 1.8),
        hip_abduction=(-0.5, 0.8),
        hip_rotation=(-0.7, 0.7),
        knee_flexion=(-0.05, 2.4),
        shoulder_flexion=(-1.0, 2.8),
        elbow_flexion=(-0.05, 2.5),
    ),
    "gait": dict(
        _LIMITS,
        pitch=(-0.5, 0.5),
        roll=(-0.5, 0.5),
        hip_flexion=(-0.6, 1.3),
        hip_abduction=(-0.4, 0.5),
        hip_rotation=(-0.5, 0.5),
        knee_flexion=(-0.05, 1.6),
        shoulder_flexion=(-1.0, 1.5),
        shoulder_abduction=(-0.3, 1.2),
        elbow_flexion=(-0.05, 1.6),
        neck_flexion=(-0.5, 0.7),
        neck_lateral=(-0.4, 0.4),
    ),
}


def joint_limits(model: str, kind: str = "thesis") -> dict:
    """DOF kind ("knee_flexion", "pitch", ...) -> (low, high) radians for one model."""
    if kind not in JOINT_LIMITS:
        raise ValueError(
            f"unknown joint limits {kind!r}; expected one of {', '.join(JOINT_LIMITS)}"
        )
    if kind == "thesis" or model == "single_limb":
        return dict(_LIMITS)
    return dict(_ANATOMICAL["gait" if model in ("walking", "lower_body") else "full"])


class _Builder:
    def __init__(self, shape: BodyShape, limits: dict | None = None):
        self.shape = shape
        self.limits = dict(_LIMITS) if limits is None else limits
        self.dofs: list[Dof] = []
        self.joints: list[Joint] = []
        self.limbs: list[Limb] = []
        self.keypoints: dict = {}

    def dof(self, name, kind="angle", limits=None):
        lo, hi = limits if limits is not None else (-np.inf, np.inf)
        self.dofs.append(Dof(name, kind, lo, hi))
        return len(self.dofs) - 1

    def joint(self, name, parent, offset, axes, translation=None):
        parent_idx = -1 if parent is None else [j.name for j in self.joints].index(parent)
        ax = tuple((np.asarray(a, dtype=float), k) for a, k in axes)
        rest = self.shape.rest.get(name, np.eye(3))
        self.joints.append(
            Joint(
                name,
                parent_idx,
                np.asarray(offset, dtype=float),
                ax,
                np.asarray(rest, dtype=float),
                translation,
            )
        )
        return len(self.joints) - 1

    def limb(
        self,
        name,
        kind,
        joint,
        direction,
        extent=(0.0, 1.0),
        far_scale=1.0,
        segment=None,
        share=1.0,
    ):
        length, r0, r1 = self.shape.segments[name] if segment is None else segment
        direction = np.asarray(direction, dtype=float)
        direction = direction / np.linalg.norm(direction)
        self.limbs.append(
            Limb(
                name,
                kind,
                joint,
                direction,
                float(length),
                np.asarray(r0, float),
                np.asarray(r1, float),
                _cross_axis(direction),
                tuple(extent),
                float(far_scale),
                float(share),
            )
        )
        return len(self.limbs) - 1

    def key(self, name, joint, local=(0.0, 0.0, 0.0)):
        self.keypoints[name] = (joint, np.asarray(local, dtype=float))


def _root(b: _Builder, rotation_axes=("yaw", "pitch", "roll")):
    tx, ty, tz = b.dof("x", "position"), b.dof("y", "position"), b.dof("z", "position")
    axes = []
    for name in rotation_axes:
        lim = None if name == "yaw" else b.limits[name]
        axes.append(({"yaw": _Z, "pitch": _Y, "roll": _X}[name], b.dof(name, "angle", lim)))
    return b.joint("root", None, np.zeros(3), axes, translation=(tx, ty, tz))


def _legs(b: _Builder, root: int, hip_dofs: int):
    for side, sign in (("right", -1.0), ("left", 1.0)):
        axes = [(-_Y, b.dof(f"{side}_hip_flexion", limits=b.limits["hip_flexion"]))]
        if hip_dofs == 3:
            axes.append(
                (sign * _X, b.dof(f"{side}_hip_abduction", limits=b.limits["hip_abduction"]))
            )
            axes.append(
                (sign * _Z, b.dof(f"{side}_hip_rotation", limits=b.limits["hip_rotation"]))
            )
        hip = b.joint(f"{side}_hip", "root", b.shape.offsets[f"{side}_hip"], axes)
        thigh = b.shape.segments[f"{side}_thigh"][0]
        knee = b.joint(
            f"{side}_knee",
            f"{side}_hip",
            [0.0, 0.0, -thigh],
            [(_Y, b.dof(f"{side}_knee_flexion", limits=b.limits["knee_flexion"]))],
        )
        b.limb(f"{side}_thigh", "thigh", hip, -_Z)
        b.limb(f"{side}_calf", "calf", knee, -_Z)
        b.key(f"{side}_hip", hip)
        b.key(f"{side}_knee", knee)
        b.key(f"{side}_ankle", knee, [0.0, 0.0, -b.shape.segments[f"{side}_calf"][0]])


def _foot(b: _Builder, side: str):
    """A foot on the calf: a 1-DOF ankle, a fixed joint at the heel, a limb to the toes.

    The ankle sits at the calf's far end (the CSV's ankle); positive flexion lifts the toes
    (dorsiflexion).  The limb is named ``{side}_sole`` (kind ``foot``); its shape comes from
    the stature (:func:`foot_segment`) unless the shape gives a segment of that name.  The
    joints CSV has no toe: fitted to it, the ankle keeps its neutral angle (fitting.py).
    """
    calf = b.shape.segments[f"{side}_calf"][0]
    heel, axis, r0, r1 = foot_segment(b.shape.stature)
    name = f"{side}_sole"
    if name in b.shape.segments:
        length, r0, r1 = b.shape.segments[name]
        axis = axis / np.linalg.norm(axis) * length
    b.joint(
        f"{side}_ankle",
        f"{side}_knee",
        [0.0, 0.0, -calf],
        [(-_Y, b.dof(f"{side}_ankle_flexion", limits=b.limits["ankle_flexion"]))],
    )
    foot = b.joint(f"{side}_foot", f"{side}_ankle", heel, [])
    direction = axis / np.linalg.norm(axis)
    b.limbs.append(
        Limb(
            name,
            "foot",
            foot,
            direction,
            float(np.linalg.norm(axis)),
            np.asarray(r0, float),
            np.asarray(r1, float),
            _cross_axis(direction),
        )
    )


# The full model's spine: where along the torso (pelvis to the base of the neck) it bends.
SPINE_AT = 0.5

HEAD_EXTENT = (0.25, 0.9)  # chin to near the crown, as fractions of base of neck -> crown
HEAD_FAR_SCALE = 0.8


def _torso_and_head(b: _Builder, root: int, spine: bool = False) -> np.ndarray | None:
    """The torso, the neck and the head; with ``spine``, the spine joint too.

    With ``spine`` the torso's limb is its lower half and the neck hangs from the spine
    joint (its degrees of freedom and the chest's limb come last: :func:`_chest`).
    Returns the spine joint's offset from the root (None without one).
    """
    tdir = np.asarray(b.shape.torso_direction, dtype=float)
    tlen = b.shape.segments["torso"][0]
    chest = None
    if spine:
        chest = tdir * tlen * SPINE_AT
        b.limb("torso", "torso", root, tdir, extent=(0.0, SPINE_AT), share=SPINE_AT)
        b.joint("spine", "root", chest, [])
    else:
        b.limb("torso", "torso", root, tdir)
    neck = b.joint(
        "neck",
        "root" if chest is None else "spine",
        tdir * tlen - (0.0 if chest is None else chest),
        [
            (_Y, b.dof("neck_flexion", limits=b.limits["neck_flexion"])),
            (-_X, b.dof("neck_lateral", limits=b.limits["neck_lateral"])),
        ],
    )
    # The head's segment runs from the base of the neck to the crown; its cylinder is
    # the head itself: above the neck (its lowest quarter) and short of the rounded
    # crown, narrowing towards it.  A cylinder over the whole segment is wider than
    # the neck and overhangs the crown: its background measurement then pulls the
    # whole body down until the cylinder sits inside the skull and the shoulders
    # (worst with the thesis's heavy head weight: the pelvis sinks within a few frames).
    b.limb("head", "head", neck, _Z, extent=HEAD_EXTENT, far_scale=HEAD_FAR_SCALE)
    b.key("thorax", neck)
    b.key("head", neck, [0.0, 0.0, b.shape.segments["head"][0]])
    return chest


def _chest(b: _Builder) -> None:
    """The spine joint's flexion and lateral bend, and the chest's limb on it.

    Added after every other degree of freedom and limb, which keep their indices.  The
    chest is the torso's upper half, its radii those of the torso there, unless the
    shape gives a segment of its own (a fitted shape, :func:`shape.with_radius_scale`).
    """
    i = [j.name for j in b.joints].index("spine")
    axes = (
        (_Y, b.dof("spine_flexion", limits=b.limits["spine_flexion"])),
        (-_X, b.dof("spine_lateral", limits=b.limits["spine_lateral"])),
    )
    b.joints[i] = replace(b.joints[i], axes=axes)
    tlen, r0, r1 = b.shape.segments["torso"]
    if "chest" in b.shape.segments:
        length, c0, c1 = b.shape.segments["chest"]
    else:
        length, c0, c1 = tlen * (1.0 - SPINE_AT), r0 + SPINE_AT * (r1 - r0), r1
    b.limb(
        "chest",
        "torso",
        i,
        b.shape.torso_direction,
        segment=(length, c0, c1),
        share=1.0 - SPINE_AT,
    )


def _arms(b: _Builder, root: int, shoulder_dofs: int, chest: np.ndarray | None = None):
    """The arms, their shoulders on the root or, ``chest`` its offset, on the spine joint."""
    for side, sign in (("right", -1.0), ("left", 1.0)):
        axes = [(-_Y, b.dof(f"{side}_shoulder_flexion", limits=b.limits["shoulder_flexion"]))]
        if shoulder_dofs == 3:
            axes.append(
                (
                    sign * _X,
                    b.dof(f"{side}_shoulder_abduction", limits=b.limits["shoulder_abduction"]),
                )
            )
            axes.append(
                (
                    sign * _Z,
                    b.dof(f"{side}_shoulder_rotation", limits=b.limits["shoulder_rotation"]),
                )
            )
        sh = b.joint(
            f"{side}_shoulder",
            "root" if chest is None else "spine",
            b.shape.offsets[f"{side}_shoulder"] - (0.0 if chest is None else chest),
            axes,
        )
        upper = b.shape.segments[f"{side}_upper_arm"][0]
        el = b.joint(
            f"{side}_elbow",
            f"{side}_shoulder",
            [0.0, 0.0, -upper],
            [(-_Y, b.dof(f"{side}_elbow_flexion", limits=b.limits["elbow_flexion"]))],
        )
        b.limb(f"{side}_upper_arm", "upper_arm", sh, -_Z)
        b.limb(f"{side}_forearm", "forearm", el, -_Z)
        b.key(f"{side}_shoulder", sh)
        b.key(f"{side}_elbow", el)
        b.key(f"{side}_wrist", el, [0.0, 0.0, -b.shape.segments[f"{side}_forearm"][0]])


def build_model(
    name: str = "walking",
    shape: BodyShape | None = None,
    *,
    torso: bool = True,
    limits: str = "thesis",
    spine: bool = False,
) -> BodyModel:
    """Build a body model by name.

    Build one of MODEL_NAMES over ``shape`` (average proportions if omitted) with the
    joint ranges ``limits`` (JOINT_LIMITS, see :func:`joint_limits`).  ``spine``: the
    full model's spine (the others have none; the setting ``spine``, on by default).
    """
    shape = shape or BodyShape.from_stature()
    b = _Builder(shape, joint_limits(name, limits))
    if name == "single_limb":
        # §4.1: one calf, its root the knee: position 3, direction 2 (the roll of a
        # round limb about its own axis is unobservable).
        root = _root(b, ("yaw", "pitch"))
        b.limb("right_calf", "calf", root, -_Z)
        b.key("right_knee", root)
        b.key("right_ankle", root, [0.0, 0.0, -shape.segments["right_calf"][0]])
    elif name in ("walking", "lower_body", "full"):
        root = _root(b)
        b.key("pelvis", root)
        if name == "lower_body" and not torso:
            b.limb("pelvis", "pelvis", root, _Z)
        _legs(b, root, 3 if name == "full" else 1)
        chest = None
        if name != "lower_body" or torso:
            chest = _torso_and_head(b, root, spine and name == "full")
        if name != "lower_body":
            _arms(b, root, 3 if name == "full" else 1, chest)
        if name == "full":  # last: the other limbs and degrees of freedom keep their indices
            for side in ("right", "left"):
                _foot(b, side)
            if chest is not None:
                _chest(b)
    else:
        raise ValueError(f"unknown body model {name!r}; expected one of {', '.join(MODEL_NAMES)}")
    model_name = name if (name != "lower_body" or torso) else "lower_body_legs"
    return BodyModel(model_name, b.dofs, b.joints, b.limbs, b.keypoints, shape)
