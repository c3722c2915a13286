# SPDX-License-Identifier: BSD-3-Clause
"""The walk: a foot-placement gait generator and the path it follows.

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

*Path.*  A slightly curved path (curvature up to 0.06 1/m); walks longer than 3.2 m
(over about 80 frames) go round a circle of radius 1.3-1.5 m instead, so the person
stays in view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import JOINT_NAMES, BodyModel
from .person import _FOOT_DROP, _FOOT_FORWARD, _FOOT_SEMI, _Person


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
        speed=speed,
        cadence=cadence,
        phase0=rng.uniform(),
        stance=rng.uniform(0.60, 0.63),
        flat_from=rng.uniform(0.08, 0.11),
        heel_off=rng.uniform(0.36, 0.42),
        heel_pitch=deg(rng.uniform(12, 20)),
        toe_pitch=deg(rng.uniform(45, 58)),
        over=rng.uniform(0.2, 0.24),
        lift=rng.uniform(0.03, 0.06) * stature / 1.75,
        step_width=rng.uniform(0.10, 0.15),
        toe_out=deg(rng.uniform(3, 9)),
        bob=rng.uniform(0.028, 0.04),
        sway=rng.uniform(0.012, 0.025),
        surge=rng.uniform(0.03, 0.07),
        pelvis_yaw=deg(rng.uniform(2, 4.5)),
        pelvis_roll=deg(rng.uniform(1.5, 3)),
        lean=deg(rng.uniform(2, 5)),
        hip_rotation=deg(rng.uniform(2, 4)),
        knee_min=deg(rng.uniform(4, 8)),
        arm_swing=deg(rng.uniform(19, 25) * (0.85 + 0.3 * (speed - 0.9) / 0.5)),
        arm_offset=deg(rng.uniform(-4, 2)),
        elbow_base=deg(rng.uniform(9, 14)),
        elbow_swing=deg(rng.uniform(14, 21)),
        arm_out=deg(rng.uniform(5, 9)),
        arm_in=deg(rng.uniform(3, 10)),
        head_down=deg(rng.uniform(2, 8)),
        nod=deg(rng.uniform(1, 2.5)),
    )


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _min_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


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
        return self.a**2 * gx / norm, self.c**2 * gz / norm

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
    return np.where(
        tau < 0.5,
        -g.toe_pitch * (1 - _smooth(tau / 0.5)),
        g.heel_pitch * _smooth((tau - 0.5) / 0.5),
    )


def _pelvis(g: _Gait, t, t_mid: float):
    """Pelvis path coordinate s, lateral offset, height change, yaw, pitch, roll.

    Relative to the path.
    """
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
        ef = np.stack(
            [np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)], axis=1
        )
        eu = np.stack(
            [-np.cos(yaw) * np.sin(pitch), -np.sin(yaw) * np.sin(pitch), np.cos(pitch)], axis=1
        )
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
        out[f"{side}_shoulder_flexion"] = (
            g.arm_offset + g.arm_swing * np.cos(w - 2 * np.pi * 0.55) + pitch
        )
        out[f"{side}_elbow_flexion"] = (
            g.elbow_base + g.elbow_swing * (1 + np.cos(w - 2 * np.pi * 0.6)) / 2
        )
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
    hip_dofs = np.array(
        [
            [model.dof_index(f"{sd}_hip_flexion"), model.dof_index(f"{sd}_hip_abduction")]
            for sd in sides
        ]
    )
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
            moved = s.copy()
            moved[:, hip_dofs[:, c]] += eps
            jac[..., c] = (model.joint_positions(moved)[:, ia] - pos) / eps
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
        bound = min(bound, float(np.min(ankles[:, k, 2] + np.sqrt(reach**2 - dxy2) - hip[:, 2])))
    return bound


def _walk(g: _Gait, person: _Person, path: "_Path", t, z0: float):
    """Model states (F, D) and feet (centres, axes) of the person walking ``path``."""
    t_mid = (t[0] + t[-1]) / 2
    states = _root_and_upper(g, person.model, path, t, t_mid, z0)
    ankles, centres, axes = _foot_frames(g, person.stature, path, t, t_mid)
    return _leg_ik(person.model, states, ankles), (centres, axes)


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
        return np.stack(
            [
                self.middle[0] + chord * np.cos(ang) - lateral * np.sin(h),
                self.middle[1] + chord * np.sin(ang) + lateral * np.cos(h),
            ],
            axis=-1,
        )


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
