# SPDX-License-Identifier: BSD-3-Clause
"""A URDF of a body model, for RViz and robot_state_publisher users.

Written from :mod:`body_tracker.body`'s model itself, so it is the tracked body:

- one link per model joint, named after it, the root link named ``base_link`` (the
  body frame the tracker publishes as ``body_pose`` and, with tf2_msgs, on TF);
- each rotational degree of freedom a ``revolute`` joint named after the degree of
  freedom (``right_knee_flexion``), in the model's order of Euler rotations, about the
  model's axis, with its limits (``continuous`` where it has none); joints with several
  degrees of freedom get an intermediate link per extra rotation
  (``neck__neck_flexion``); a static rest rotation is a ``fixed`` joint;
- each limb a cylinder visual on its joint's link (URDF cylinders are round: the
  radius is the mean of the limb's semi-axes, the length the cylinder's part of the
  segment).

The root's position and rotation (x, y, z, yaw, pitch, roll) are not joints: they are
the pose of ``base_link`` in the world frame.  The revolute joints are exactly the
names of the tracker's JointState (``joint_state_layout: angles``).
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from .body import BodyModel

_Z = np.array([0.0, 0.0, 1.0])


def root_dofs(model: BodyModel) -> list[int]:
    """Indices of the root's degrees of freedom (its position and world rotation)."""
    root = model.joints[0]
    out = list(root.translation or ())
    out += [k for _, k in root.axes]
    return sorted(out)


def angle_dofs(model: BodyModel) -> list[int]:
    """Indices of the joint angles: every degree of freedom but the root's."""
    skip = set(root_dofs(model))
    return [k for k in range(model.dim) if k not in skip]


def rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.asin(max(-1.0, min(1.0, -float(r[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
        yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    else:  # gimbal lock: put it all in yaw
        roll, yaw = 0.0, math.atan2(-float(r[0, 1]), float(r[1, 1]))
    return roll, pitch, yaw


def z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z to the unit vector ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    c = float(_Z @ d)
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])  # pi about x
    axis = np.cross(_Z, d)
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s = math.sqrt(max(0.0, 1 - c * c))
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _nums(values) -> str:
    return " ".join(f"{float(v) + 0.0:.6g}" for v in values)  # + 0.0: no "-0"


def _origin(xyz=(0.0, 0.0, 0.0), rot=None) -> str:
    r = (0.0, 0.0, 0.0) if rot is None else rpy(rot)
    return f'<origin xyz="{_nums(xyz)}" rpy="{_nums(r)}"/>'


def model_urdf(model: BodyModel, name: str = "body", base_link: str = "base_link") -> str:
    """The URDF (an XML string) of ``model``."""
    link_of = {0: base_link}
    for j, joint in enumerate(model.joints[1:], start=1):
        link_of[j] = joint.name
    visuals: dict = {j: [] for j in range(len(model.joints))}
    for limb in model.limbs:
        e0, e1 = limb.extent
        length = limb.length * (e1 - e0)
        radius = float(np.mean(np.concatenate([limb.radii0, limb.radii1 * limb.far_scale])))
        centre = limb.direction * limb.length * 0.5 * (e0 + e1)
        visuals[limb.joint].append(
            f"    <visual name={quoteattr(limb.name)}>{_origin(centre, z_to(limb.direction))}"
            f'<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
            f'<material name="body"/></visual>'
        )
    links, joints = [], []

    def link(lname: str, j: int | None) -> None:
        body = "\n".join(visuals[j]) if j is not None else ""
        links.append(
            f"  <link name={quoteattr(lname)}>" + (f"\n{body}\n  " if body else "") + "</link>"
        )

    link(base_link, 0)
    for j, joint in enumerate(model.joints[1:], start=1):
        parent = link_of[joint.parent]
        steps = list(joint.axes)
        has_rest = not np.allclose(joint.rest, np.eye(3))
        origin = _origin(joint.offset)
        if not steps:
            joints.append(
                f'  <joint name={quoteattr(joint.name + "__fixed")} type="fixed">{origin}'
                f"<parent link={quoteattr(parent)}/><child link={quoteattr(link_of[j])}/></joint>"
            )
            link(link_of[j], j)
            continue
        for i, (axis, k) in enumerate(steps):
            dof = model.dofs[k]
            last = i == len(steps) - 1 and not has_rest
            child = link_of[j] if last else f"{joint.name}__{dof.name}"
            if np.isfinite(dof.low) and np.isfinite(dof.high):
                kind, limit = (
                    "revolute",
                    (
                        f'<limit lower="{dof.low:.6g}" upper="{dof.high:.6g}" '
                        'effort="0" velocity="10"/>'
                    ),
                )
            else:
                kind, limit = "continuous", ""
            joints.append(
                f'  <joint name={quoteattr(dof.name)} type="{kind}">'
                f"{origin if i == 0 else _origin()}"
                f"<parent link={quoteattr(parent)}/><child link={quoteattr(child)}/>"
                f'<axis xyz="{_nums(axis)}"/>{limit}</joint>'
            )
            link(child, j if last else None)
            parent = child
        if has_rest:
            joints.append(
                f'  <joint name={quoteattr(joint.name + "__rest")} type="fixed">'
                f"{_origin(rot=joint.rest)}"
                f"<parent link={quoteattr(parent)}/><child link={quoteattr(link_of[j])}/></joint>"
            )
            link(link_of[j], j)
    return "\n".join(
        [
            '<?xml version="1.0"?>',
            (
                f"<!-- body_tracker model '{model.name}' ({model.dim} DOF): "
                "written by body_tracker.urdf -->"
            ),
            f"<robot name={quoteattr(name)}>",
            '  <material name="body"><color rgba="0.1 0.4 0.9 0.8"/></material>',
            *links,
            *joints,
            "</robot>",
            "",
        ]
    )
