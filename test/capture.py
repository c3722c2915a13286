# SPDX-License-Identifier: BSD-3-Clause
"""The shared real capture (../shared/data/pose2sim_balancing) for the tests that use it.

Those tests skip cleanly where ../shared is absent (``footage``); the project never
copies the capture in.
"""

from pathlib import Path

import pytest

from body_tracker.importer import ImportJob, import_footage

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose2sim_balancing"
footage = pytest.mark.skipif(
    not (DATA / "Calib_qualisys.toml").is_file(), reason=f"real footage not present at {DATA}"
)


def import_capture(out: Path, **options):
    """The whole capture with its keypoints, imported at half size into ``out``."""
    return import_footage(
        ImportJob(
            videos=[str(DATA / f"cam0{k}.mp4") for k in range(1, 5)],
            calib=DATA / "Calib_qualisys.toml",
            out=out,
            trc=DATA / "BalancingTrial_0-100.trc",
            scale=0.5,
            **options,
        )
    )
