# SPDX-License-Identifier: BSD-3-Clause
"""Output paths (body_tracker.paths) and the joints CSV appender, without ROS."""

import numpy as np
import pytest

from body_tracker.errors import InputError
from body_tracker.joints import HEADER, JointsAppender, check_joints_output, read_joints
from body_tracker.paths import (
    check_distinct_outputs,
    check_output_dir,
    check_output_file,
    same_file,
)


def test_appender_writes_the_header_once_and_appends(tmp_path):
    path = tmp_path / "r.csv"
    a = JointsAppender(path)
    a.write(0, np.zeros((15, 3)))
    a.close()
    b = JointsAppender(path)
    assert b.appended
    b.write(1, np.full((15, 3), np.nan))
    b.close()
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(HEADER) and len(lines) == 3
    track = read_joints(path)
    assert list(track.frames) == [0, 1] and np.isnan(track.positions[1]).all()


def test_appender_refuses_other_files_and_leaves_them(tmp_path):
    for text in ("frame,x\n1,2\n", "\n\nframe\n", "hello"):
        path = tmp_path / "other.csv"
        path.write_text(text)
        with pytest.raises(InputError, match="refusing to append"):
            JointsAppender(path)
        assert path.read_text() == text
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    JointsAppender(empty).close()
    assert empty.read_text() == ",".join(HEADER) + "\n"


def test_replacing_a_file_that_is_not_a_joints_csv_is_refused(tmp_path):
    path = tmp_path / "r.csv"
    assert check_joints_output(path, "--out") is False  # missing: written
    path.write_text(",".join(HEADER) + ",note\n0," + ",".join(["1.0"] * 45) + ",x\n")
    assert check_joints_output(path, "--out") is True  # extra columns: still one
    with pytest.raises(InputError, match="refusing to append"):
        check_joints_output(path, append=True)  # its rows would not line up
    for text in ("frame,x\n1,2\n", "notes\n", "\x89PNG"):
        path.write_text(text)
        with pytest.raises(InputError, match=r"--out .*r.csv: exists and is not a joints CSV"):
            check_joints_output(path, "--out")
        assert path.read_text() == text


def test_output_checks(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("x")
    (tmp_path / "d").mkdir()
    assert same_file(tmp_path / "d" / ".." / "in.csv", src)
    with pytest.raises(InputError, match="same file as --init"):
        check_output_file(tmp_path / "d" / ".." / "in.csv", "--out", {"--init": src})
    link = tmp_path / "link.csv"
    link.symlink_to(src)
    with pytest.raises(InputError, match="same file as --init"):
        check_output_file(link, "--out", {"--init": src})
    with pytest.raises(InputError, match="is a directory"):
        check_output_file(tmp_path / "d", "--out")
    with pytest.raises(InputError, match="does not exist"):
        check_output_file(tmp_path / "nope" / "r.csv", "--out", create_parents=False)
    check_output_file(tmp_path / "nope" / "r.csv", "--out")  # creatable
    with pytest.raises(InputError, match="in.csv is not a directory"):
        check_output_file(src / "r.csv", "--out")
    with pytest.raises(InputError, match="lies inside the sequence"):
        check_output_file(
            tmp_path / "d" / "x.jpg", "--out", protected_dirs={"the sequence": tmp_path / "d"}
        )
    with pytest.raises(InputError, match="does not exist"):
        check_output_dir(tmp_path / "missing", "overlay_dir", create=False)
    with pytest.raises(InputError, match="both name"):
        check_distinct_outputs({"--out": tmp_path / "a", "--diagnostics": tmp_path / "." / "a"})
