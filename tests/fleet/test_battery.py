"""A drone with a small battery in the loopback fleet: it returns alone, the others fly on.

`radswarm demo` with a scenario whose `[[swarm.uas]]` gives uas2 a 6 Wh battery (the others
keep the default 100 Wh): once its autopilot reports less than the mission's 20 % reserve,
its agent sends it home (RTL) and declares `returning`, the brain re-spaces the formation over
uas0 and uas1, the dashboard shows why (the agent's health in the drone's alarms), and the two
others keep flying the contour after uas2 has landed. What the drones do is read from the
autopilot emulators' telemetry, via the dashboard's `/api/state`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.radswarm_child import api_state as _state
from tests.radswarm_child import radswarm_child

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "services" / "sim" / "scenarios" / "cs137_contour.toml"
SMALL_WH = 6.0
"""≈ 58 s armed at 300 W before 80 % of it is used."""

pytestmark = [pytest.mark.mesh, pytest.mark.slow, pytest.mark.timeout(420)]


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[str]:
    scenario = tmp_path / "small_battery.toml"
    scenario.write_text(
        SCENARIO.read_text() + f"\n[[swarm.uas]]\nindex = 2\nbattery_capacity_wh = {SMALL_WH}\n"
    )
    args = ["demo", "--scenario", str(scenario), "--duration", "360",
            "--out", str(tmp_path / "out"), "--no-live", "--http", "127.0.0.1:0"]  # fmt: skip
    with radswarm_child(args) as demo:
        yield demo.dashboard_url()


def _until(url: str, what: str, predicate: Callable[[dict], bool], timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        state = _state(url)
        if predicate(state):
            return state
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {timeout_s} s; last state: "
                         + json.dumps({u["id"]: [u["mode"], u["armed"], u["battery"]]
                                       for u in state["uas"]}))  # fmt: skip


def _drone(state: dict, uas: str) -> dict:
    return next(u for u in state["uas"] if u["id"] == uas)


def _slots(state: dict) -> list[str]:
    command = state["swarm"]["command"]
    return sorted(command["slots"]) if command else []


def _flying(state: dict, uas: str) -> bool:
    d = _drone(state, uas)
    return d["armed"] and d["mode"] == "GUIDED" and (d["position"] or {}).get("up_m", 0) > 8.0


def test_a_drone_low_on_battery_returns_and_the_others_fly_on(fleet: str) -> None:
    url = fleet
    _until(url, "three flying", lambda s: all(_flying(s, u) for u in ("uas0", "uas1", "uas2")),
           180)  # fmt: skip
    assert _slots(_state(url)) == ["uas0", "uas1", "uas2"]

    state = _until(url, "uas2 returns", lambda s: _drone(s, "uas2")["mode"] == "RTL", 120)
    low = _drone(state, "uas2")["battery"]["fraction"]
    assert low < 0.2, "it returned below the mission's 20 % reserve, not before"
    assert all(_drone(state, u)["battery"]["fraction"] > 0.5 for u in ("uas0", "uas1"))
    state = _until(url, "the operator sees why",
                   lambda s: any("battery" in a["text"] and "reserve" in a["text"]
                                 for a in _drone(s, "uas2")["alarms"]), 10)  # fmt: skip
    state = _until(url, "slots without uas2", lambda s: _slots(s) == ["uas0", "uas1"], 15)
    assert _flying(state, "uas0") and _flying(state, "uas1")

    _until(url, "uas2 landed", lambda s: not _drone(s, "uas2")["armed"], 120)
    t_end = time.monotonic() + 15.0
    while time.monotonic() < t_end:  # the mission goes on with the rest
        state = _state(url)
        assert _flying(state, "uas0") and _flying(state, "uas1"), "the others stopped"
        assert _slots(state) == ["uas0", "uas1"]
        assert state["swarm"]["command"]["mode"] == "contour"
        time.sleep(1.0)
    why = [a["text"] for a in _drone(state, "uas2")["alarms"] if a["kind"] == "service_unhealthy"]
    assert any("out of the formation: battery" in t and "reserve 20 %" in t for t in why), why
