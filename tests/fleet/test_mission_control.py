"""Mission control on a loopback fleet, from a shell: `radswarm demo --staged` (three emulated
drones, every service its own process over Zenoh), an operator made with `radswarm operator
add`, and `radswarm mission start|pause|resume|abort` through the ground station's console.

Before the start every drone answers its preflight queryable: one whose RTK is lost shows no-go
on the board, in `radswarm preflight` and refuses the start; once it has RTK again the start
needs no override. The drones must stay on the ground until the start, take off on it, hold on
pause (the formation's centre stops), fly on after resume, one drone returns to launch on its
own recall while the others fly on, and the abort lands the rest; `mission.mcap` records every
action with the operator's name. What the drones do is read from the autopilot emulators'
telemetry, via the dashboard's `/api/state` (mode, armed, height).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.radswarm_child import REPO, radswarm_child
from tests.radswarm_child import api_state as _state

PASSWORD = "alice-password"

pytestmark = [pytest.mark.mesh, pytest.mark.slow, pytest.mark.timeout(480)]


def _radswarm(*args: str, stdin: str | None = None, env: dict[str, str] | None = None):
    return subprocess.run(
        [sys.executable, "-m", "services", *args], cwd=REPO, input=stdin, capture_output=True,
        text=True, timeout=120, env={**os.environ, **(env or {})},
    )  # fmt: skip


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[tuple[str, Path, Callable[[], None]]]:
    tmp = tmp_path
    operators = tmp / "operators.json"
    added = _radswarm("operator", "add", "alice", "--role", "operator", "--password-stdin",
                      "--file", str(operators), stdin=PASSWORD + "\n")  # fmt: skip
    assert added.returncode == 0, added.stderr
    out = tmp / "out"
    # --insecure: plain tcp, so that `radswarm preflight` below reads the ground router
    args = ["demo", "--staged", "--drones", "3", "--duration", "400", "--out", str(out),
            "--no-live", "--http", "127.0.0.1:0", "--operators", str(operators),
            "--insecure"]  # fmt: skip
    with radswarm_child(args, marker="log in with") as demo:
        yield demo.dashboard_url(), out, demo.stop


def _until(url: str, what: str, predicate: Callable[[dict], bool], timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        state = _state(url)
        if predicate(state):
            return state
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {timeout_s} s; last state: "
                         + json.dumps({u["id"]: [u["mode"], u["armed"], u["position"]]
                                       for u in state["uas"]}))  # fmt: skip


def _mission(url: str, *args: str) -> dict:
    done = _radswarm("mission", *args, "--console", url, "--operator", "alice",
                     env={"RADSWARM_PASSWORD": PASSWORD})  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def _up(u: dict) -> float:
    return u["position"]["up_m"] if u["position"] else 0.0


def test_start_pause_resume_recall_abort(fleet: tuple[str, Path, Callable[[], None]]) -> None:
    url, out, stop = fleet
    _until(url, "three agents up", lambda s: sum(u["agent"] for u in s["uas"]) == 3, 120)
    time.sleep(3.0)
    assert all(not u["armed"] and _up(u) < 1.0 for u in _state(url)["uas"]), "flew before start"
    _until(
        url,
        "every drone answers preflight",
        lambda s: _verdicts(s) == {"uas0": "warn", "uas1": "warn", "uas2": "warn"},
        60,
    )
    board = _board(_state(url))  # a plain mesh: no certificate (a loaded host may add a slow
    # round trip to the ground, also a warning)
    assert "certificate: plain mesh: no certificate" in board["uas0"]["reasons"]
    assert all(
        r.startswith(("certificate:", "ground: round trip")) for r in board["uas0"]["reasons"]
    )

    _faults(out, {"uas1": {"gps": "3d"}})  # RTK lost on uas1
    state = _until(url, "uas1 no-go", lambda s: _verdicts(s).get("uas1") == "no-go", 30)
    assert any(r.startswith("nav: no RTK") for r in _board(state)["uas1"]["reasons"])
    shell = _radswarm("preflight", "--fleet", "demo", "--router", _ground_router(out),
                      "--uas", "uas1")  # fmt: skip
    assert shell.returncode == 1, shell.stdout + shell.stderr
    assert "uas1  NO-GO" in shell.stdout and "no RTK" in shell.stdout
    refused = _radswarm("mission", "start", "--console", url, "--operator", "alice",
                        env={"RADSWARM_PASSWORD": PASSWORD})  # fmt: skip
    assert refused.returncode == 1 and "preflight is not go for uas1 (no-go)" in refused.stderr

    _faults(out, {"uas1": {"gps": "rtk_fixed"}})
    _until(url, "uas1 back to warn", lambda s: _verdicts(s).get("uas1") == "warn", 30)
    event = _mission(url, "start")  # warnings do not block: no override
    assert event["action"] == "start" and event["mode"] == "contour"
    _until(url, "airborne", lambda s: all(u["armed"] and _up(u) > 8.0 for u in s["uas"]), 120)

    _mission(url, "pause")
    _until(url, "brain holds", lambda s: s["swarm"]["command"]["mode"] == "hold", 30)
    held = _stopped_centre(url, 20.0)  # the centre decelerates (accel-limited), then stands
    time.sleep(3.0)
    later = _state(url)["swarm"]["command"]["center_m"]
    assert abs(later[0] - held[0]) < 0.02 and abs(later[1] - held[1]) < 0.02

    _mission(url, "resume")
    _until(url, "flying again", lambda s: s["swarm"]["command"]["mode"] == "contour", 30)

    recall = _mission(url, "abort", "--uas", "uas2", "--action", "rtl")
    assert recall["action"] == "return" and recall["uas_id"] == "uas2"
    _until(url, "uas2 returns", lambda s: _drone(s, "uas2")["mode"] == "RTL", 60)
    state = _until(url, "slots without uas2",
                   lambda s: _slots(s) == ["uas0", "uas1"], 30)  # fmt: skip
    assert all(_drone(state, u)["mode"] == "GUIDED" for u in ("uas0", "uas1"))

    _mission(url, "abort", "--action", "land")
    _until(url, "uas0 and uas1 land",
           lambda s: all(_drone(s, u)["mode"] == "LAND" or not _drone(s, u)["armed"]
                         for u in ("uas0", "uas1")), 60)  # fmt: skip
    _until(url, "everyone down", lambda s: all(not u["armed"] for u in s["uas"]), 240)

    stop()
    events = _control_events(out / "mission.mcap")
    assert [e["action"] for e in events] == ["start", "pause", "resume", "return", "abort"]
    assert all(e["operator"] == "alice" for e in events)
    assert "override_reason" not in events[0]
    assert events[0]["preflight"] == {"uas0": "warn", "uas1": "warn", "uas2": "warn"}


def _board(state: dict) -> dict[str, dict]:
    return {v["uas_id"]: v for v in state["console"]["preflight"]}


def _verdicts(state: dict) -> dict[str, str]:
    return {u: v["verdict"] for u, v in _board(state).items()}


def _faults(out: Path, faults: dict) -> None:
    """Inject faults in the emulated world (`faults.json`, written atomically)."""
    path = out / "run" / "faults.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(faults))
    tmp.replace(path)


def _ground_router(out: Path) -> str:
    """The ground router's endpoint, from its `router up` log line."""
    for line in (out / "logs" / "router-ground.log").read_text().splitlines():
        record = json.loads(line)
        if record.get("msg") == "router up":
            return record["listen"][0]
    raise AssertionError("no 'router up' line in the ground router's log")


def _stopped_centre(url: str, timeout_s: float) -> list[float]:
    """The brain's commanded centre once it moved less than 1 cm in a second."""
    deadline = time.monotonic() + timeout_s
    last = _state(url)["swarm"]["command"]["center_m"]
    while time.monotonic() < deadline:
        time.sleep(1.0)
        now = _state(url)["swarm"]["command"]["center_m"]
        if abs(now[0] - last[0]) < 0.01 and abs(now[1] - last[1]) < 0.01:
            return now
        last = now
    raise AssertionError(f"the centre did not stop within {timeout_s} s of the pause")


def _drone(state: dict, uas: str) -> dict:
    return next(u for u in state["uas"] if u["id"] == uas)


def _slots(state: dict) -> list[str]:
    return sorted(state["swarm"]["command"]["slots"]) if state["swarm"]["command"] else []


def _control_events(path: Path) -> list[dict]:
    with path.open("rb") as handle:
        events = [
            json.loads(m.data)
            for _, c, m in make_reader(handle).iter_messages()
            if c.topic == "/events"
        ]
    return [e for e in events if e.get("kind") == "mission_control"]
