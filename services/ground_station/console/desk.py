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

if TYPE_CHECKING:
    from services.ground_station.service import GroundStation

log = logging.getLogger(__name__)

MissionSigner = Callable[[Mission], Mission]
RECENT_EVENTS = 50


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


def _action(value: object) -> AbortAction | None:
    if value is None or value in ("land", "rtl"):
        return value  # type: ignore[return-value]
    raise ControlError(f"action must be 'land' or 'rtl', got {value!r}", 400)
