"""Survey missions on the dashboard: the area and lane progress in the snapshot, and the
console's survey refusals over HTTP (the field named in the answer, counted per field)."""

from __future__ import annotations

import msgspec

from services.ground_station.dashboard.state import DashboardState
from shared import keys
from shared.messages import SwarmState
from tests.dashboard import fixtures as fx
from tests.dashboard.test_console_api import (  # noqa: F401  (fixtures used by name)
    ALICE,
    _client,
    make_console,
    operators,
)


def _survey_state(done: int, total: int) -> SwarmState:
    return SwarmState(
        t_ns=fx.T0_NS, seq=1, brain_id="brain", mode="survey", members=["uas0"], t_avg_cps=0.0,
        grad_east_cps_per_m=0.0, grad_north_cps_per_m=0.0, theta_h_rad=0.0, heading_rad=0.0,
        error_cps=0.0, r_c=0.0, spin_rate_radps=0.0, estimator="survey",
        survey_lanes_done=done, survey_lanes_total=total,
    )  # fmt: skip


def test_snapshot_carries_the_survey_area_and_the_lanes_flown() -> None:
    state = DashboardState(fx.FLEET)
    survey = msgspec.structs.replace(
        fx.mission(), mode="survey", area_min_m=(0.0, 0.0), area_max_m=(80.0, 60.0),
        line_spacing_m=5.0,
    )  # fmt: skip
    state.on_message(keys.mission(fx.FLEET), survey, fx.T0_NS)
    state.on_message(keys.swarm_state(fx.FLEET), _survey_state(3, 12), fx.T0_NS)
    snapshot = state.snapshot(fx.T0_NS)
    assert snapshot["mission"]["survey"] == {
        "area_min_m": [0.0, 0.0], "area_max_m": [80.0, 60.0], "line_spacing_m": 5.0
    }  # fmt: skip
    assert snapshot["swarm"]["state"]["survey"] == {"lanes_done": 3, "lanes_total": 12}
    paused = msgspec.structs.replace(survey, mode="hold", t_ns=fx.T0_NS + 1)
    state.on_message(keys.mission(fx.FLEET), paused, fx.T0_NS)
    held = msgspec.structs.replace(_survey_state(3, 12), mode="hold", seq=2)
    state.on_message(keys.swarm_state(fx.FLEET), held, fx.T0_NS)
    snapshot = state.snapshot(fx.T0_NS)
    assert snapshot["mission"]["survey"] is not None  # the area stays shown while paused
    assert snapshot["swarm"]["state"]["survey"] == {"lanes_done": 3, "lanes_total": 12}
    contour = msgspec.structs.replace(survey, mode="contour", t_ns=fx.T0_NS + 2)
    state.on_message(keys.mission(fx.FLEET), contour, fx.T0_NS)
    for key, message in fx.swarm():  # a contour brain: no lanes
        state.on_message(key, message, fx.T0_NS)
    snapshot = state.snapshot(fx.T0_NS)
    assert snapshot["mission"]["survey"] is None and snapshot["swarm"]["state"]["survey"] is None


async def test_a_refused_survey_names_its_field_and_is_counted(make_console) -> None:  # noqa: F811
    async for console in make_console():
        async with _client() as http:
            async with http.post(console.url + "api/login", json=ALICE) as r:
                csrf = {"X-CSRF-Token": (await r.json())["csrf_token"]}
            body = {"mode": "survey", "area_min_m": [0.0, 0.0], "area_max_m": [80.0, 200.0],
                    "line_spacing_m": 5.0}  # fmt: skip
            async with http.post(console.url + "api/mission", json=body, headers=csrf) as r:
                answer = await r.json()
                assert r.status == 400 and answer["field"] == "area_max_m"
                assert "outside the geofence" in answer["error"]
            body["area_max_m"] = [80.0, 60.0]
            async with http.post(console.url + "api/mission", json=body, headers=csrf) as r:
                assert r.status == 200
                assert (await r.json())["control"]["plan"]["line_spacing_m"] == 5.0
            async with http.get(console.url + "api/state") as r:
                counters = (await r.json())["console"]["counters"]
        assert counters["refused_field_area_max_m"] == 1 and counters["refused_actions"] == 1
        assert [m.mode for m in console.mission_server.put_missions] == ["hold"]  # staged
