# SPDX-License-Identifier: BSD-3-Clause
"""The URDF written from the body model: parsed with xml.etree, its kinematics the model's."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from body_tracker.body import MODEL_NAMES, build_model, rotation_about
from body_tracker.urdf import angle_dofs, model_urdf, rpy, z_to


def _rot_rpy(r, p, y):
    return (
        rotation_about(np.array([0.0, 0, 1]), y)
        @ rotation_about(np.array([0.0, 1, 0]), p)
        @ rotation_about(np.array([1.0, 0, 0]), r)
    )


def _nums(text):
    return np.array([float(v) for v in text.split()])


def _forward(root, q: dict):
    """World pose (R, p) of every link, base_link at the origin."""
    pose = {"base_link": (np.eye(3), np.zeros(3))}
    joints = root.findall("joint")
    pending = list(joints)
    while pending:
        for j in list(pending):
            parent = j.find("parent").get("link")
            if parent not in pose:
                continue
            pr, pp = pose[parent]
            o = j.find("origin")
            r = _rot_rpy(*_nums(o.get("rpy")))
            p = pp + pr @ _nums(o.get("xyz"))
            rot = pr @ r
            if j.get("type") in ("revolute", "continuous"):
                rot = rot @ rotation_about(_nums(j.find("axis").get("xyz")), q[j.get("name")])
            pose[j.find("child").get("link")] = (rot, p)
            pending.remove(j)
    return pose


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_urdf_joints_and_limbs_match_the_model(name, rng):
    model = build_model(name)
    root = ET.fromstring(model_urdf(model))
    assert root.tag == "robot"
    moving = [j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"]
    assert sorted(moving) == sorted(model.dof_names[k] for k in angle_dofs(model))
    names = [ln.get("name") for ln in root.findall("link")]
    assert len(names) == len(set(names)) and "base_link" in names
    visuals = root.findall("link/visual")
    assert sorted(v.get("name") for v in visuals) == sorted(model.limb_names)
    if name == "full":  # the feet: a revolute ankle on each calf, the foot's link fixed to it
        by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
        for side in ("right", "left"):
            ankle, foot = by_child[f"{side}_ankle"], by_child[f"{side}_foot"]
            assert ankle.get("name") == f"{side}_ankle_flexion"
            assert ankle.get("type") == "revolute"
            assert ankle.find("parent").get("link") == f"{side}_knee"
            assert foot.get("type") == "fixed"
            assert foot.find("parent").get("link") == f"{side}_ankle"
            assert root.find(f"link[@name='{side}_foot']/visual").get("name") == f"{side}_sole"
    for _ in range(3):
        state = model.clip(model.neutral_state() + rng.normal(0, 0.4, model.dim))
        for k in range(model.dim):
            if k not in angle_dofs(model):
                state[k] = 0.0  # base_link = world
        q = {model.dof_names[k]: state[k] for k in angle_dofs(model)}
        pose = _forward(root, q)
        rot, pos = model.forward(state[None])
        for j, joint in enumerate(model.joints[1:], start=1):
            np.testing.assert_allclose(pose[joint.name][1], pos[0, j], atol=1e-5)
            np.testing.assert_allclose(pose[joint.name][0], rot[0, j], atol=1e-5)
        geom = model.limb_geometry(state[None])
        for li, limb in enumerate(model.limbs):
            link = "base_link" if limb.joint == 0 else model.joints[limb.joint].name
            (v,) = [
                v
                for v in root.findall(f"link[@name='{link}']/visual")
                if v.get("name") == limb.name
            ]
            lr, lp = pose[link]
            o = v.find("origin")
            centre = lp + lr @ _nums(o.get("xyz"))
            axis = lr @ _rot_rpy(*_nums(o.get("rpy"))) @ np.array([0.0, 0, 1])
            np.testing.assert_allclose(
                centre, 0.5 * (geom.start[0, li] + geom.end[0, li]), atol=1e-5
            )
            np.testing.assert_allclose(axis, geom.axis[0, li], atol=1e-5)
            length = float(v.find("geometry/cylinder").get("length"))
            assert length == pytest.approx(
                np.linalg.norm(geom.end[0, li] - geom.start[0, li]), abs=1e-5
            )


def test_rotation_helpers(rng):
    for _ in range(20):
        r = _rot_rpy(*rng.uniform(-3, 3, 3))
        np.testing.assert_allclose(_rot_rpy(*rpy(r)), r, atol=1e-9)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        np.testing.assert_allclose(z_to(d) @ [0, 0, 1], d, atol=1e-12)
    np.testing.assert_allclose(z_to(np.array([0, 0, -1.0])) @ [0, 0, 1], [0, 0, -1], atol=1e-12)


@pytest.mark.slow
def test_the_urdf_command(tmp_path):
    import subprocess
    import sys

    from body_tracker.synth import synthesize

    r = subprocess.run(
        [sys.executable, "-m", "body_tracker.cli", "urdf", "--model", "walking"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    root = ET.fromstring(r.stdout)
    assert {j.get("name") for j in root.findall("joint")} >= {"right_knee_flexion", "neck_lateral"}
    seq = synthesize(tmp_path / "s", frames=1, seed=1)
    out = tmp_path / "body.urdf"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "body_tracker.cli",
            "urdf",
            "--model",
            "lower_body",
            "--init",
            str(seq.truth_path),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    fitted = ET.parse(out).getroot()
    assert "right_hip_flexion" in {j.get("name") for j in fitted.findall("joint")}
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "body_tracker.cli",
            "urdf",
            "--init",
            str(seq.truth_path),
            "--out",
            str(seq.truth_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "refusing" in r.stderr and "Traceback" not in r.stderr
