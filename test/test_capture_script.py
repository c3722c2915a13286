# SPDX-License-Identifier: BSD-3-Clause
"""scripts/capture.py: the shared capture tracked with several seeds, summed up.

Bad arguments are refused in one line before any work; on the capture (skipped where
../shared is absent) two seeds of three frames are imported, tracked, compared with
the peer's keypoints and summed up, and a second call reuses the import.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from capture import DATA, footage
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "capture.py"


def _script():
    spec = importlib.util.spec_from_file_location("capture_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_seed_ranges_and_lists():
    script = _script()
    assert script.parse_seeds("0-3") == [0, 1, 2, 3]
    assert script.parse_seeds("0,3,5-6") == [0, 3, 5, 6]


@pytest.mark.parametrize(
    "args, says",
    [
        (["--seeds", "one"], "--seeds"),
        (["--jobs", "0"], "--jobs"),
        (["--data", "/nonexistent/capture"], "/nonexistent/capture"),
    ],
)
def test_bad_arguments_end_in_one_line(tmp_path, capsys, args, says):
    assert _script().main([str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("capture.py: error:") and says in err[0]
    assert not (tmp_path / "capture" / "capture.json").exists()


@footage
def test_two_seeds_on_the_capture(tmp_path, capsys):
    script = _script()
    args = [str(tmp_path), "--data", str(DATA), "--seeds", "0-1", "--frames", "3"]
    assert script.main([*args, "--", "--particles", "100"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line[:4].strip() in ("0", "1")]
    assert [r[0] for r in rows] == ["0", "1"]
    for r in rows:  # mean, median, worst frame (mm), CPU s per frame
        mean, median, worst, cpu = map(float, r[1:5])
        assert 0 < median <= worst and mean <= worst and cpu > 0
        assert mean < 90  # three frames from the peer's first row stay on the person
    assert "over 2 seeds: mean" in out and "lost (mean > 90 mm): 0" in out
    assert "per joint (mm): pelvis" in out
    for s in (0, 1):
        assert len((tmp_path / "runs" / f"s{s}.csv").read_text().splitlines()) == 4  # 3 rows
    stamp = tmp_path / "capture" / "capture.json"
    before = stamp.stat().st_mtime_ns
    assert script.main([*args, "--seeds", "1", "--name", "again", "--", "--particles", "50"]) == 0
    assert stamp.stat().st_mtime_ns == before  # the import reused
    assert "1 seeds, options: --particles 50" in capsys.readouterr().out
