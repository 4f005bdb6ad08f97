"""The main job end to end: `radswarm demo` as a user runs it, every product checked."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.mesh, pytest.mark.slow, pytest.mark.timeout(300)]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("demo")
    result = subprocess.run(
        [sys.executable, "-m", "services", "demo", "--duration", "50", "--out", str(out),
         "--no-live", "--http", "127.0.0.1:0"],
        cwd=REPO, capture_output=True, text=True, timeout=280,
    )  # fmt: skip
    return out, result


def test_demo_succeeds_and_loses_nothing(
    demo_run: tuple[Path, subprocess.CompletedProcess],
) -> None:
    out, result = demo_run
    assert result.returncode == 0, result.stdout + result.stderr
    assert "mission succeeded" in result.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fused_lost"] == 0
    assert metrics["time_to_contour_s"] is not None
    assert metrics["contour_rel_rmse"] <= 0.08
    assert metrics["uas"] == ["uas0", "uas1", "uas2"]


def test_track_and_measurements(demo_run: tuple[Path, subprocess.CompletedProcess]) -> None:
    out, _ = demo_run
    with (out / "track.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == [
        "t_s", "center_x_m", "center_y_m", "uas0_x_m", "uas0_y_m", "uas1_x_m", "uas1_y_m",
        "uas2_x_m", "uas2_y_m",
    ]  # fmt: skip
    assert len(rows) > 40 * 20
    with (out / "measurements.csv").open() as handle:
        measurements = list(csv.DictReader(handle))
    sensors = {m["sensor_id"].split("-")[0] for m in measurements}
    assert sensors == {"czt", "clyc"}
    assert all(-90 <= float(m["lat_deg"]) <= 90 for m in measurements)


def test_mcap_has_fixes_and_streams(demo_run: tuple[Path, subprocess.CompletedProcess]) -> None:
    out, _ = demo_run
    with (out / "mission.mcap").open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        topics = {c.topic for c in summary.channels.values()}
    assert "foxglove.LocationFix" in schemas and "FusedMeasurement" in schemas
    assert {"/uas0/location", "rs/demo/swarm/cmd", "rs/demo/uas/uas1/fused"} <= topics
