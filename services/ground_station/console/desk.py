"""The mission desk: operators' actions → `MissionControl` → the ground station's mission path.

Thin wiring: the desk asks the preflight source about the drones that are up, lets the pure
`MissionControl` decide, passes the revision through the mission signer and hands it to
`GroundStation.put_mission`, which serves it on `rs/{f}/mission` and records the revision and
the event (naming the operator) in `mission.mcap`. Refusals are counted and logged, and change
nothing.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from services.ground_station.console.control import ControlError, MissionControl, Outcome
from services.ground_station.console.preflight import DroneVerdict, NoPreflight, PreflightSource
from shared.messages import AbortAction, Mission
from shared.swarm.refine import RefineTarget

if TYPE_CHECKING:
    from services.ground_station.service import GroundStation

log = logging.getLogger(__name__)

MissionSigner = Callable[[Mission], Mission]
RECENT_EVENTS = 50
TARGET_FIELDS = ("east_m", "north_m", "radius_m")


def unsigned(mission: Mission) -> Mission:
    """The mission signer seam: every revision passes here before it is put on the mesh.

    No signer is configured, so the revision goes out as built; a signer with the ground's
    identity replaces this function (`MissionDesk.sign_mission`)."""
    return mission


@dataclass
class MissionDesk:
    station: GroundStation
    control: MissionControl
    drones: Callable[[], list[str]]
    """The UAS whose agent is up (the dashboard's view of the liveliness tokens)."""
    preflight: PreflightSource = field(default_factory=NoPreflight)
    sign_mission: MissionSigner = unsigned
    clock_ns: Callable[[], int] = time.time_ns
    choose_refine: Callable[[], RefineTarget | None] = lambda: None
    """The target a refine leg without one flies: the least certain live source estimate."""
    events: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=RECENT_EVENTS))

    def verdicts(self) -> dict[str, DroneVerdict]:
        return self.preflight.verdicts(sorted(self.drones()), self.clock_ns())

    def act(self, action: str, operator: str, body: dict[str, Any]) -> dict[str, Any]:
        """Run one action for `operator`; the recorded event. Raises `ControlError` if refused."""
        now = self.clock_ns()
        control = self.control
        try:
            outcome: Outcome
            if action == "start":
                reason = body.get("override_reason", "")
                if not isinstance(reason, str):
                    raise ControlError("override_reason must be a string", 400)
                outcome = control.start(operator, now, self.verdicts(), reason)
            elif action == "pause":
                outcome = control.pause(operator, now)
            elif action == "resume":
                outcome = control.resume(operator, now)
            elif action == "abort":
                outcome = control.abort(operator, now, _action(body.get("action")))
            elif action in ("return", "land"):
                uas = body.get("uas_id")
                if not isinstance(uas, str) or uas not in self.drones():
                    raise ControlError(f"no drone {uas!r} is up", 404)
                recall: AbortAction = "rtl" if action == "return" else "land"
                outcome = control.recall(operator, now, uas, recall)
            elif action == "edit":
                outcome = control.edit(operator, now, body)
            elif action == "refine":
                target, how = self._refine_target(body)
                outcome = control.refine(operator, now, target, target_from=how, **_note(body))
            elif action == "refine_end":
                none_flown = body.get("none_flown", False)
                if not isinstance(none_flown, bool):
                    raise ControlError("none_flown must be true or false", 400)
                note = _note(body)
                outcome = control.refine_end(operator, now, require_leg=not none_flown, **note)
            else:
                raise ControlError(f"unknown action {action!r}", 404)
        except ControlError as error:
            log.warning(
                "mission control refused",
                extra={"fields": {"action": action, "operator": operator, "reason": str(error)}},
            )
            raise
        self.station.put_mission(self.sign_mission(outcome.mission), outcome.event)
        self.events.append(outcome.event)
        return outcome.event

    def _refine_target(self, body: dict[str, Any]) -> tuple[RefineTarget, str]:
        """The body's target (`east_m`, `north_m`, `radius_m`, optional `channel`), or with
        none of them the least certain estimate; a partial or non-numeric one is refused."""
        given = [name for name in TARGET_FIELDS if name in body]
        if not given:
            chosen = self.choose_refine()
            if chosen is None:
                raise ControlError("no source estimate to refine: give east_m, north_m, radius_m")
            return chosen, "estimate"
        if len(given) != len(TARGET_FIELDS):
            raise ControlError("a refine target needs east_m, north_m and radius_m together", 400)
        values = [body[name] for name in TARGET_FIELDS]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            raise ControlError("east_m, north_m and radius_m must be numbers", 400)
        channel = body.get("channel", "gross")
        if not isinstance(channel, str) or not 1 <= len(channel) <= 64:
            raise ControlError("channel must be a string of 1 to 64 characters", 400)
        east, north, radius = (float(v) for v in values)
        return RefineTarget(east, north, radius, channel), "request"


def _note(body: dict[str, Any]) -> dict[str, str]:
    """The body's optional `reason` for the record (at most 200 characters)."""
    reason = body.get("reason", "")
    if not isinstance(reason, str) or len(reason) > 200:
        raise ControlError("reason must be a string of at most 200 characters", 400)
    return {"reason": reason} if reason else {}


def _action(value: object) -> AbortAction | None:
    if value is None or value in ("land", "rtl"):
        return value  # type: ignore[return-value]
    raise ControlError(f"action must be 'land' or 'rtl', got {value!r}", 400)
