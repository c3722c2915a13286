# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from body_tracker.errors import InputError
from body_tracker.evaluation import evaluate, format_report
from body_tracker.joints import JointTrack, read_joints, write_joints


def test_humaneva_error_over_common_joints(tmp_path):
    truth = np.zeros((3, 15, 3))
    result = np.zeros((3, 15, 3))
    result[0, :, 0] = 0.010  # 10 mm on every joint
    result[1, :5, 1] = 0.030  # 30 mm on 5 joints, 0 on the rest
    result[1, 5:] = np.nan  # ...which are unknown in the result
    result[2, 0, 2] = 0.150
    ev = evaluate(JointTrack(np.array([0, 1, 2]), result), JointTrack(np.array([0, 1, 2]), truth))
    assert ev.per_frame_mm[0] == pytest.approx(10.0)
    assert ev.per_frame_mm[1] == pytest.approx(30.0)  # mean over the 5 known joints only
    assert ev.per_frame_mm[2] == pytest.approx(10.0)
    assert ev.mean_mm == pytest.approx(50.0 / 3)
    assert ev.worst_frame == 1 and ev.max_frame_mm == pytest.approx(30.0)
    assert ev.per_joint_mm["pelvis"] == pytest.approx((10 + 30 + 150) / 3)
    assert ev.per_joint_mm["left_wrist"] == pytest.approx(5.0)  # frames 0 and 2


def test_frames_are_matched_by_index_and_unmatched_counted():
    truth = JointTrack(np.array([5, 6]), np.zeros((2, 15, 3)))
    res = JointTrack(np.array([6, 7]), np.full((2, 15, 3), 0.001))
    ev = evaluate(res, truth)
    assert ev.frames == 1 and ev.frames_skipped == 1
    with pytest.raises(InputError):
        evaluate(JointTrack(np.array([9]), np.zeros((1, 15, 3))), truth)


def test_csv_round_trip_with_unknowns_and_extra_columns(tmp_path):
    pos = np.random.default_rng(0).normal(size=(4, 15, 3))
    pos[2, 3] = np.nan
    p = tmp_path / "j.csv"
    write_joints(p, [10, 11, 12, 13], pos)
    header = p.read_text().splitlines()[0].split(",")
    assert (
        header[:4] == ["frame", "pelvis_x", "pelvis_y", "pelvis_z"]
        and header[-1] == "left_wrist_z"
    )
    assert len(header) == 46
    back = read_joints(p)
    np.testing.assert_allclose(back.positions, pos, atol=1e-6)
    lines = p.read_text().splitlines()
    p.write_text("\n".join([lines[0] + ",note"] + [ln + ",x" for ln in lines[1:]]) + "\n")
    np.testing.assert_allclose(read_joints(p).positions, pos, atol=1e-6)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "is empty"),
        ("x,y\n1,2\n", "first column must be 'frame'"),
        ("frame,pelvis_x\n", "no rows"),
        ("frame,pelvis_x\nzero,1\n", "not an integer"),
        ("frame,pelvis_x\n0,abc\n", "not a number"),
    ],
)
def test_bad_csv(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=message):
        read_joints(p)


def test_a_frame_given_twice_with_different_values_is_refused(tmp_path):
    p = tmp_path / "j.csv"
    p.write_text("frame,pelvis_x\n0,1.0\n1,2.0\n0,1.5\n")
    with pytest.raises(InputError, match=r"j.csv:4: frame 0 has a second, different row .*line 2"):
        read_joints(p)
    p.write_text("frame,pelvis_x\n0,1.0\n1,\n0,1.0\n1,\n")  # repeated as it was: read once
    assert list(read_joints(p).frames) == [0, 1]


def test_what_the_mean_leaves_out_is_said():
    truth = np.zeros((2, 15, 3))
    result = np.full((2, 15, 3), 0.01)
    result[:, 14] = np.nan  # left_wrist: no value in the result
    truth[:, 2] = np.nan  # head: none in the truth
    result[1, 0, 0] = 1e300  # pelvis in frame 1: no person is there
    ev = evaluate(JointTrack(np.array([0, 1]), result), JointTrack(np.array([0, 1]), truth))
    assert ev.not_compared == {
        "head": "no value in the ground truth",
        "left_wrist": "no value in the result",
    }
    assert ev.implausible == ["the result frame 1 pelvis_x = 1e+300"]
    assert ev.per_joint_mm["pelvis"] == pytest.approx(10.0 * np.sqrt(3))  # frame 0's only
    text = format_report(ev)
    assert "over 2 frames" in text
    assert "not in the mean: head (no value in the ground truth); left_wrist (no value in" in text
    assert "left out as unknown: 1 implausible value (more than 10000 m" in text


def test_nothing_to_compare_says_why():
    truth = JointTrack(np.array([0]), np.zeros((1, 15, 3)))
    lower = np.full((1, 15, 3), np.nan)
    lower[0, 3:9] = 0.0  # the legs only
    upper = np.full((1, 15, 3), np.nan)
    upper[0, 9:] = 0.0
    with pytest.raises(InputError, match="no joint is known in both .*knows right_hip"):
        evaluate(JointTrack(np.array([0]), lower), JointTrack(np.array([0]), upper))
    with pytest.raises(InputError, match="3 implausible values .*leave no joint"):
        one = np.full((1, 15, 3), np.nan)
        one[0, 0] = 1e300
        evaluate(JointTrack(np.array([0]), one), truth)
    with pytest.raises(InputError, match=r"no frame in common \(the result has frames 3..4"):
        evaluate(JointTrack(np.array([3, 4]), np.zeros((2, 15, 3))), truth)
    ev = evaluate(truth, truth)
    assert format_report(ev).splitlines()[0] == "mean 0.0 mm over 1 frame only (frame 0)"
