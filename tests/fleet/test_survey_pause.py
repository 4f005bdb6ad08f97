"""A survey paused and resumed from the console on a loopback fleet keeps its lanes.

`radswarm demo --staged` with the short survey (three 30 m lanes) and two drones, so one of
them flies two lanes; an operator from `radswarm operator add` starts, pauses and resumes with
`radswarm mission`. The lanes flown (`swarm.state.survey` in `/api/state`, from the brain's
`SwarmState`) must survive the pause — shown while the agents hold, never falling after the
resume — and the demo must end on its own with every lane flown.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from tests.fleet.test_mission_control import PASSWORD, _mission, _radswarm, _until
from tests.radswarm_child import REPO, radswarm_child
from tests.radswarm_child import api_state as _state

SCENARIO = REPO / "services" / "sim" / "scenarios" / "survey_short.toml"

pytestmark = [pytest.mark.mesh, pytest.mark.slow, pytest.mark.timeout(480)]


def _lanes(state: dict) -> int | None:
    swarm = state["swarm"]["state"]
    return None if swarm is None or swarm["survey"] is None else swarm["survey"]["lanes_done"]


def test_a_paused_survey_goes_on_with_its_lanes(tmp_path: Path) -> None:
    operators = tmp_path / "operators.json"
    added = _radswarm("operator", "add", "alice", "--role", "operator", "--password-stdin",
                      "--file", str(operators), stdin=PASSWORD + "\n")  # fmt: skip
    assert added.returncode == 0, added.stderr
    out = tmp_path / "out"
    args = ["demo", "--staged", "--scenario", str(SCENARIO), "--drones", "2", "--out", str(out),
            "--no-live", "--http", "127.0.0.1:0", "--operators", str(operators),
            "--insecure"]  # fmt: skip
    with radswarm_child(args, marker="log in with") as demo:
        url = demo.dashboard_url()
        _until(url, "two agents up", lambda s: sum(u["agent"] for u in s["uas"]) == 2, 120)
        start = _mission(url, "start", "--override", "no preflight needed for this test")
        assert start["mode"] == "survey"
        state = _until(url, "a lane flown", lambda s: (_lanes(s) or 0) >= 1, 180)
        _mission(url, "pause")
        held = _until(url, "the brain holds", lambda s: s["swarm"]["state"]["mode"] == "hold", 30)
        at_pause = _lanes(held)
        assert at_pause is not None and at_pause >= (_lanes(state) or 0)
        assert held["swarm"]["state"]["survey"]["lanes_total"] == 3
        time.sleep(3.0)
        _mission(url, "resume")
        seen = []
        deadline = time.monotonic() + 180
        while demo.process.poll() is None and time.monotonic() < deadline:
            try:
                lanes = _lanes(_state(url))
            except OSError:  # the survey ended: the demo is stopping
                break
            if lanes is not None:
                seen.append(lanes)
            time.sleep(0.5)
        demo.process.wait(timeout=150)
        assert demo.process.returncode == 0, demo.output[-3000:]
    assert seen and min(seen) >= at_pause, seen  # resumed, not re-planned from lane 0
    assert "survey complete: every lane flown" in demo.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["survey_lanes_done"] == metrics["survey_lanes_total"] == 3
