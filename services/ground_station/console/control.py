"""Mission control: the operator's actions as new revisions of the one `Mission` message.

Pure (no I/O, no clock: `now_ns` comes in). The ground keeps the *plan* (the mission as
written: mode seek, contour or survey, contour level or survey area, altitude, geofence,
speed) and a state; every action yields the next `Mission` revision to put on `rs/{f}/mission`,
the path agents and the brain already follow, so the agents' freshness, fence and replay rules
apply unchanged:

| action | from | revision put |
|---|---|---|
| start | staged, aborted | the plan's mode (recalls cleared) |
| pause | running | mode `hold`: every agent holds where it is |
| resume | paused | the plan's mode again |
| abort (land / rtl) | running, paused | mode `abort`, `on_abort` = the action |
| return / land one drone | running, paused | the same mode, the drone added to `recalled` |
| edit | any | the new plan, in the mode the state calls for |
| refine | running | mode `refine`: the swarm orbits the target (`refine_*` fields) |
| refine_end | running, in mode refine | the plan's mode again |

A refine leg (the ground's automatic refiner, `issued_by` `auto-refiner`, or an operator) keeps
the mission running: a recall during it keeps the orbit, pause and resume put the plan's mode
back afterwards, an edit flies the new plan.

Each revision's `t_ns` is above the previous one (services keep the newest; agents fly again
only for a newer one) and carries the operator in `issued_by`. Starting is refused while a
drone's preflight is no-go or unknown unless an override reason is given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import msgspec

from services.ground_station.console.preflight import DroneVerdict, blockers
from services.ground_station.console.survey_check import check_survey
from shared.messages import AbortAction, Mission, MissionMode, Recall
from shared.swarm.refine import RefineTarget
from shared.swarm.survey import SurveyError

State = Literal["staged", "running", "paused", "aborted"]
FLY_MODES = ("seek", "contour", "survey")
MAX_REASON_CHARS = 500
EDITABLE = frozenset(
    {
        "mission_id", "mode", "contour_cps", "roi", "altitude_m", "radius_m", "max_speed_mps",
        "max_accel_mps2", "spin_min_radps", "spin_max_radps", "start_east_m", "start_north_m",
        "on_abort", "geofence", "datum_lat_deg", "datum_lon_deg", "datum_alt_m",
        "area_min_m", "area_max_m", "line_spacing_m",
    }
)  # fmt: skip
"""The plan's fields an edit may change (the header, the fleet and the recalls it may not)."""
FIXED_IN_FLIGHT = ("mission_id", "datum_lat_deg", "datum_lon_deg", "datum_alt_m")
"""Agents fix the datum for their process and the brain restarts on a new id: not mid-flight."""


class ControlError(Exception):
    """An action refused: `status` is the HTTP status the console answers with."""

    def __init__(self, message: str, status: int = 409, **detail: Any) -> None:
        super().__init__(message)
        self.status = status
        self.detail = detail


@dataclass(frozen=True)
class Outcome:
    """The revision to put and the event to record (who did what, and why)."""

    mission: Mission
    event: dict[str, Any]


@dataclass
class MissionControl:
    plan: Mission
    staged: bool = False
    """True: the ground serves the plan in mode `hold` until an operator starts it."""
    state: State = "running"
    current: Mission = field(init=False)
    recalled: dict[str, AbortAction] = field(default_factory=dict)
    refining: RefineTarget | None = None
    """The orbit in force while the mission flies a refine leg; None otherwise."""

    def __post_init__(self) -> None:
        self.recalled = {r.uas_id: r.action for r in self.plan.recalled}
        if self.staged or self.plan.mode not in FLY_MODES:
            self.state = "staged" if self.plan.mode != "abort" else "aborted"
            mode: MissionMode = "hold" if self.plan.mode != "abort" else "abort"
            self.current = msgspec.structs.replace(self.plan, mode=mode)
        else:
            self.state = "running"
            self.current = self.plan

    # --- actions ----------------------------------------------------------------------------

    def start(
        self,
        operator: str,
        now_ns: int,
        verdicts: Mapping[str, DroneVerdict],
        override_reason: str = "",
    ) -> Outcome:
        self._require(("staged", "aborted"), "start")
        if self.plan.mode not in FLY_MODES:
            raise ControlError(
                f"the plan's mode is {self.plan.mode}: edit it to {' or '.join(FLY_MODES)}"
            )
        if not verdicts:
            raise ControlError("no drone is up: nothing to start")
        reason = _reason(override_reason)
        blocking = blockers(verdicts)
        if blocking and not reason:
            raise ControlError(
                "preflight is not go for "
                + ", ".join(f"{v.uas_id} ({v.verdict})" for v in blocking)
                + ": start refused without an override reason",
                status=428,
                blockers=[v.as_dict() for v in blocking],
            )
        self.recalled = {}
        self.state = "running"
        detail: dict[str, Any] = {
            "preflight": {u: v.verdict for u, v in sorted(verdicts.items())},
        }
        if blocking:
            detail["override_reason"] = reason
        return self._put("start", operator, now_ns, self.plan.mode, **detail)

    def pause(self, operator: str, now_ns: int) -> Outcome:
        self._require(("running",), "pause")
        self.state = "paused"
        return self._put("pause", operator, now_ns, "hold")

    def resume(self, operator: str, now_ns: int) -> Outcome:
        self._require(("paused",), "resume")
        self.state = "running"
        self.refining = None
        return self._put("resume", operator, now_ns, self.plan.mode)

    def refine(self, operator: str, now_ns: int, target: RefineTarget, **detail: Any) -> Outcome:
        """A refine leg: orbit `target`. Refused (400) when the orbit leaves the geofence."""
        self._require(("running",), "refine")
        previous, in_force = self.refining, self.current
        self.refining = target
        try:
            outcome = self._put("refine", operator, now_ns, "refine", **detail)
            # as receivers will decode it: the ranges too, not only the cross-field rules
            msgspec.convert(msgspec.to_builtins(outcome.mission), Mission)
        except (msgspec.ValidationError, ValueError) as error:
            self.refining, self.current = previous, in_force
            raise ControlError(f"refine: {error}", 400) from error
        return outcome

    def refine_end(
        self, operator: str, now_ns: int, *, require_leg: bool = True, **detail: Any
    ) -> Outcome:
        """The refinement is over: the plan's mode again. `require_leg=False` (a pass that
        flew nothing: every estimate settled) puts that revision while the plan flies, to
        mark the end; it changes nothing in flight."""
        self._require(("running",), "end a refinement")
        if self.refining is None and require_leg:
            raise ControlError("cannot end a refinement: no refine leg is flying")
        self.refining = None
        return self._put("refine_end", operator, now_ns, self.plan.mode, **detail)

    def abort(self, operator: str, now_ns: int, action: AbortAction | None = None) -> Outcome:
        self._require(("running", "paused"), "abort")
        chosen = action or self.plan.on_abort
        self.state = "aborted"
        return self._put("abort", operator, now_ns, "abort", on_abort=chosen)

    def recall(self, operator: str, now_ns: int, uas_id: str, action: AbortAction) -> Outcome:
        verb = "return" if action == "rtl" else "land"
        self._require(("running", "paused"), verb)
        if uas_id in self.recalled:
            raise ControlError(f"{uas_id} is already recalled ({self.recalled[uas_id]})")
        self.recalled[uas_id] = action
        return self._put(verb, operator, now_ns, self.current.mode, uas_id=uas_id)

    def edit(self, operator: str, now_ns: int, changes: Mapping[str, Any]) -> Outcome:
        plan = edited_plan(self.plan, changes)
        if self.state in ("running", "paused"):
            moved = [f for f in FIXED_IN_FLIGHT if getattr(plan, f) != getattr(self.plan, f)]
            if moved:
                raise ControlError(
                    f"{', '.join(moved)} cannot change while the mission flies (abort first)"
                )
        self.plan = plan
        self.refining = None
        mode = {"running": plan.mode, "paused": "hold", "staged": "hold", "aborted": "abort"}
        changed = sorted(k for k in changes if k in EDITABLE)
        return self._put("edit", operator, now_ns, mode[self.state], changed=changed)

    # --- views ------------------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """What the console shows: the state, the plan (to edit) and the recalled drones."""
        plan = msgspec.to_builtins(self.plan)
        headers = ("schema", "version", "t_ns", "seq", "recalled", "issued_by", "signer", "sig")
        for header in headers:
            plan.pop(header, None)
        return {
            "state": self.state,
            "plan": plan,
            "recalled": dict(sorted(self.recalled.items())),
            "revision": {"t_ns": self.current.t_ns, "seq": self.current.seq,
                         "mode": self.current.mode, "issued_by": self.current.issued_by},
            "refine": None if self.refining is None else {
                "east_m": self.refining.east_m, "north_m": self.refining.north_m,
                "radius_m": self.refining.radius_m, "channel": self.refining.channel,
            },
        }  # fmt: skip

    # --- internals --------------------------------------------------------------------------

    def _require(self, states: tuple[State, ...], action: str) -> None:
        if self.state not in states:
            raise ControlError(
                f"cannot {action}: the mission is {self.state} (allowed when {' or '.join(states)})"
            )

    def _put(
        self,
        action: str,
        operator: str,
        now_ns: int,
        mode: MissionMode,
        *,
        on_abort: AbortAction | None = None,
        **detail: Any,
    ) -> Outcome:
        previous = self.current
        t_ns = max(now_ns, previous.t_ns + 1)
        orbit: dict[str, Any] = {}
        if mode == "refine" and self.refining is not None:
            t = self.refining
            orbit = {"refine_east_m": t.east_m, "refine_north_m": t.north_m,
                     "refine_radius_m": t.radius_m, "refine_channel": t.channel}  # fmt: skip
        mission = msgspec.structs.replace(
            self.plan,
            t_ns=t_ns,
            seq=previous.seq + 1,
            mode=mode,
            on_abort=on_abort or self.plan.on_abort,
            recalled=[Recall(u, a) for u, a in sorted(self.recalled.items())],
            issued_by=operator,
            **orbit,
        )
        self.current = mission
        event = {
            "kind": "mission_control",
            "action": action,
            "operator": operator,
            "mission_id": mission.mission_id,
            "mode": mission.mode,
            "state": self.state,
            "t_ns": t_ns,
            "seq": mission.seq,
            **({"on_abort": mission.on_abort} if mode == "abort" else {}),
            **({"refine": _leg(orbit)} if orbit else {}),
            **detail,
        }
        return Outcome(mission, event)


def _leg(orbit: Mapping[str, Any]) -> dict[str, Any]:
    """A refine revision's target as its event records it (`east_m`, `north_m`, …)."""
    return {name.removeprefix("refine_"): value for name, value in orbit.items()}


def edited_plan(plan: Mission, changes: Mapping[str, Any]) -> Mission:
    """The plan with `changes` applied, validated as a `Mission` is on the wire (400 if not);
    a survey's area and spacing first, field by field (the refusal's `field` names it)."""
    unknown = sorted(set(changes) - EDITABLE)
    if unknown:
        raise ControlError(f"not editable: {', '.join(unknown)}", status=400)
    data = msgspec.to_builtins(plan)
    for name, value in changes.items():
        if name == "geofence" and isinstance(value, dict):
            data["geofence"] = {**data["geofence"], **value}
        else:
            data[name] = value
    if data.get("mode") == "survey":
        try:
            check_survey(data)
        except SurveyError as error:
            raise ControlError(str(error), status=400, field=error.field) from error
    try:
        edited = msgspec.convert(data, Mission)
    except (msgspec.ValidationError, ValueError) as error:
        raise ControlError(f"mission: {error}", status=400) from error
    if edited.mode not in FLY_MODES:
        raise ControlError(
            f"a plan's mode is {' or '.join(FLY_MODES)} (pause and abort are actions)", 400
        )
    return edited


def _reason(text: str) -> str:
    reason = " ".join(str(text or "").split())
    if len(reason) > MAX_REASON_CHARS:
        raise ControlError(f"an override reason has at most {MAX_REASON_CHARS} characters", 400)
    return reason
