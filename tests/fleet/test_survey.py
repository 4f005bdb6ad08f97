"""A survey mission flown by the emulated fleet: the lanes are shared, flown, and it ends."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "services" / "sim" / "scenarios" / "survey_short.toml"

pytestmark = [pytest.mark.mesh, pytest.mark.slow, pytest.mark.timeout(300)]


def test_short_survey_covers_its_area_and_ends(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "services", "demo", "--scenario", str(SCENARIO),
         "--out", str(tmp_path), "--no-live", "--http", "off"],
        cwd=REPO, capture_output=True, text=True, timeout=280,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "survey complete: every lane flown" in result.stdout  # it ended, not timed out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["mode"] == "survey"
    assert metrics["survey_lanes_total"] == 3 == metrics["survey_lanes_done"]
    assert metrics["survey_coverage"] >= 0.95
    assert metrics["duration_s"] < 140.0  # well before the scenario's 150 s
    assert metrics["uas"] == ["uas0", "uas1", "uas2"]
