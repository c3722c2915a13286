# SPDX-License-Identifier: BSD-3-Clause
"""The replay node plays an imported sequence like MoBo.

``mobo_root`` and the imported calibration.yaml loaded with ``--params-file`` (a real node
process on the loopback-only graph that conftest.py set up).
"""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

pytestmark = pytest.mark.ros

pytest.importorskip("rclpy")

from test_import import FRAMES, H, W, _cameras, write_toml, write_video  # noqa: E402

from body_tracker.bag import BagReader  # noqa: E402
from body_tracker.cli import main  # noqa: E402
from body_tracker.pipeline import node_command, ros_param  # noqa: E402


def test_replay_node_writes_and_plays_an_imported_sequence(tmp_path, capsys):
    cams = _cameras()
    write_toml(tmp_path / "Calib.toml", cams)
    write_video(tmp_path / "cam_a.avi", cams[0], W, H)
    write_video(tmp_path / "cam_b.avi", cams[1], W - 4, H)
    out = tmp_path / "seq"
    assert (
        main(
            [
                "import",
                "--videos",
                f"{tmp_path / 'cam_a.avi'},{tmp_path / 'cam_b.avi'}",
                "--calib",
                str(tmp_path / "Calib.toml"),
                "--out",
                str(out),
                "--subject",
                "00007",
            ]
        )
        == 0
    )
    capsys.readouterr()
    bag = tmp_path / "bag"
    args = (
        ["--params-file", str(out / "calibration.yaml")]
        + ros_param("mobo_root", out)
        + ros_param("subject", "00007")
        + ros_param("walk", "trial")
        + ros_param("fps", 60.0)
        + ros_param("write_bag", str(bag))
        + ros_param("rate", 50.0)
        + ros_param("exit_at_end", True)
        + ros_param("publish_clock", False)
    )
    r = subprocess.run(
        node_command("replay", args), capture_output=True, text=True, timeout=120, env=os.environ
    )
    assert r.returncode == 0, r.stdout + r.stderr
    with BagReader(bag) as reader:
        assert reader.image_topics == ["/cam_a/image_raw", "/cam_b/image_raw"]
        assert {t.message_count for t in reader.topics.values()} == {FRAMES}
        stamps = sorted({m.log_time_ns for m in reader.messages()})
        assert stamps == [round(k * 1e9 / 60.0) for k in range(FRAMES)]
        img = next(reader.messages(["/cam_b/image_raw"])).message()
        assert (img.width, img.height) == (W, H) and img.data.size == W * H * 3
        assert np.asarray(img.data).any()
