"""Mission control as Mission revisions: the state machine, the preflight gate and its
override, recalls, edits; and the agent's and brain's reading of the new fields."""

from __future__ import annotations

import msgspec
import pytest

from services.ground_station.console.control import ControlError, MissionControl
from services.ground_station.console.preflight import DroneVerdict, NoPreflight
from shared.mesh.codec import Codec, encode
from shared.messages import Mission, Recall
from tests.dashboard import fixtures as fx

GO = {"uas0": DroneVerdict("uas0", "go"), "uas1": DroneVerdict("uas1", "warn", ("low sats",))}


def test_staged_plan_is_served_in_hold_and_started_with_go() -> None:
    control = MissionControl(fx.mission(), staged=True)
    assert control.state == "staged" and control.current.mode == "hold"
    outcome = control.start("alice", fx.T0_NS - 5, GO)  # a clock behind the file: t_ns still grows
    assert outcome.mission.mode == "contour" and outcome.mission.issued_by == "alice"
    assert outcome.mission.t_ns > fx.T0_NS and outcome.mission.seq == 1
    assert outcome.event["action"] == "start" and outcome.event["operator"] == "alice"
    assert "override_reason" not in outcome.event
    assert outcome.event["preflight"] == {"uas0": "go", "uas1": "warn"}


def test_start_refused_on_no_go_or_unknown_without_a_typed_reason() -> None:
    control = MissionControl(fx.mission(), staged=True)
    verdicts = {**GO, "uas2": DroneVerdict("uas2", "no-go", ("no RTK",))}
    with pytest.raises(ControlError) as refused:
        control.start("alice", fx.T0_NS, verdicts)
    assert refused.value.status == 428 and "uas2 (no-go)" in str(refused.value)
    assert refused.value.detail["blockers"][0]["reasons"] == ["no RTK"]
    with pytest.raises(ControlError):
        control.start("alice", fx.T0_NS, verdicts, "   ")  # blank is no reason
    assert control.state == "staged"  # a refusal changes nothing
    unknown = NoPreflight().verdicts(["uas0"], fx.T0_NS)
    outcome = control.start("alice", fx.T0_NS, unknown, "  field  check\\n done ")
    assert outcome.event["override_reason"] == "field check\\n done"
    assert outcome.event["preflight"] == {"uas0": "unknown"}


def test_no_drone_up_refuses_start() -> None:
    with pytest.raises(ControlError, match="no drone"):
        MissionControl(fx.mission(), staged=True).start("alice", fx.T0_NS, {})


def test_pause_resume_abort_and_wrong_order() -> None:
    control = MissionControl(fx.mission())  # a flying mission file: running at once
    assert control.state == "running" and control.current.mode == "contour"
    with pytest.raises(ControlError, match="cannot resume: the mission is running"):
        control.resume("alice", fx.T0_NS)
    times = []
    for action, mode in (("pause", "hold"), ("resume", "contour")):
        outcome = getattr(control, action)("bob", fx.T0_NS + 10)
        assert outcome.mission.mode == mode
        times.append(outcome.mission.t_ns)
    outcome = control.abort("bob", fx.T0_NS + 10, "rtl")
    assert (outcome.mission.mode, outcome.mission.on_abort) == ("abort", "rtl")
    assert outcome.event["on_abort"] == "rtl" and control.state == "aborted"
    assert times[0] < times[1] < outcome.mission.t_ns  # strictly newer revisions
    with pytest.raises(ControlError):
        control.pause("bob", fx.T0_NS + 20)
    again = control.start("bob", fx.T0_NS + 30, GO)  # an aborted mission can fly again
    assert again.mission.mode == "contour" and again.mission.on_abort == "land"


def test_recall_one_drone_and_start_clears_recalls() -> None:
    control = MissionControl(fx.mission())
    outcome = control.recall("alice", fx.T0_NS + 1, "uas1", "rtl")
    assert outcome.mission.mode == "contour"
    assert outcome.mission.recall_of("uas1") == "rtl" and outcome.mission.recall_of("uas0") is None
    assert outcome.event["action"] == "return" and outcome.event["uas_id"] == "uas1"
    with pytest.raises(ControlError, match="already recalled"):
        control.recall("alice", fx.T0_NS + 2, "uas1", "land")
    paused = control.pause("alice", fx.T0_NS + 3)
    assert paused.mission.recall_of("uas1") == "rtl"  # a pause keeps the recall
    control.abort("alice", fx.T0_NS + 4)
    assert control.start("alice", fx.T0_NS + 5, GO).mission.recalled == []


def test_edit_validates_and_keeps_the_datum_while_flying() -> None:
    control = MissionControl(fx.mission(), staged=True)
    outcome = control.edit(
        "alice", fx.T0_NS, {"mode": "seek", "altitude_m": 15.0, "geofence": {"max_up_m": 50.0}}
    )
    assert outcome.mission.mode == "hold"  # staged: the new plan waits for a start
    assert control.plan.mode == "seek" and control.plan.geofence.max_up_m == 50.0
    assert control.plan.geofence.min_east_m == -50.0  # the rest of the fence kept
    assert outcome.event["changed"] == ["altitude_m", "geofence", "mode"]
    for bad, why in (
        ({"altitude_m": 80.0}, "exceeds the geofence"),
        ({"fleet_id": "other"}, "not editable: fleet_id"),
        ({"mode": "hold"}, "seek or contour"),
        ({"max_speed_mps": "fast"}, "Expected `float`"),
        ({"geofence": {"min_east_m": 500.0}}, "geofence min must be below max"),
    ):
        with pytest.raises(ControlError, match=why) as refused:
            control.edit("alice", fx.T0_NS, bad)
        assert refused.value.status == 400
    control.start("alice", fx.T0_NS, GO)
    with pytest.raises(ControlError, match="datum_lat_deg cannot change while the mission flies"):
        control.edit("alice", fx.T0_NS, {"datum_lat_deg": 37.0})
    flying = control.edit("alice", fx.T0_NS, {"max_speed_mps": 1.5})
    assert flying.mission.mode == "seek" and flying.mission.max_speed_mps == 1.5


def test_new_mission_fields_round_trip_and_old_payloads_decode() -> None:
    mission = Mission(**{**_fields(fx.mission()), "recalled": [Recall("uas1", "land")],
                         "issued_by": "alice"})  # fmt: skip
    back = Codec(Mission).decode(encode(mission))
    assert back.recall_of("uas1") == "land" and back.issued_by == "alice"
    older = msgspec.to_builtins(fx.mission())  # an older sender: no recalls, no issuer
    del older["recalled"], older["issued_by"], older["signer"], older["sig"]  # nor signature
    old = Codec(Mission).decode(msgspec.msgpack.encode(older))
    assert old.recalled == [] and old.issued_by == ""
    with pytest.raises(ValueError, match="recalled at most once"):
        Mission(**{**_fields(fx.mission()), "recalled": [Recall("u", "land"), Recall("u", "rtl")]})
    with pytest.raises(ValueError):
        Recall("uas/1", "land")


def _fields(mission: Mission) -> dict[str, object]:
    return {f: getattr(mission, f) for f in mission.__struct_fields__ if f != "schema"}
