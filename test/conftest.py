# SPDX-License-Identifier: BSD-3-Clause
"""Shared fixtures: small cameras and scenes built in memory.

Before any test can import rclpy, DDS is confined to this machine: loopback only,
the package's Fast DDS profile and a domain of this run's own (../shared/ros/README.md).
Node tests inherit this environment in the processes they start.
"""

import os

from body_tracker.rosenv import confine_this_process

confine_this_process(int(os.environ.get("BODY_TRACKER_TEST_DOMAIN", 10 + os.getpid() % 90)))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from body_tracker.camera import TsaiCamera, angles_zyx, look_at  # noqa: E402


def tsai_camera(
    name="cam",
    center=(0.0, -4.0, 1.0),
    target=(0.0, 0.0, 0.9),
    kappa1=4e-4,
    f=8.0,
    cx=322.0,
    cy=240.0,
    sx=1.0,
    width=640,
    height=486,
):
    rot, t = look_at(np.asarray(center, float), np.asarray(target, float))
    rx, ry, rz = angles_zyx(rot)
    return TsaiCamera(
        name,
        width,
        height,
        ncx=640.0,
        nfx=640.0,
        dx=0.0098,
        dy=0.0098,
        dpx=0.0098,
        dpy=0.0098,
        cx=cx,
        cy=cy,
        sx=sx,
        f=f,
        kappa1=kappa1,
        tx=t[0] * 1000,
        ty=t[1] * 1000,
        tz=t[2] * 1000,
        rx=rx,
        ry=ry,
        rz=rz,
    )


def pytest_sessionstart(session):
    """Compile the tracker's sample loops once per test session.

    Compile the tracker's sample loops once, before any test starts a node: the node
    processes then load them from numba's on-disk cache instead of each compiling them.
    """
    from body_tracker.body import build_model
    from body_tracker.measurements import warm_up

    model = build_model("walking")
    state = model.neutral_state()
    state[2] = 0.95
    warm_up(tsai_camera(), model.limb_geometry(state[None]))


@pytest.fixture
def camera():
    return tsai_camera()


@pytest.fixture
def three_cameras():
    return [
        tsai_camera("a", (0.5, -5.0, 1.5)),
        tsai_camera("b", (4.0, -3.0, 2.0), kappa1=-3e-4),
        tsai_camera("c", (-3.5, -3.5, 1.2), kappa1=6e-4),
    ]


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
