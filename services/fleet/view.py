"""The live fleet view: what each drone is doing, built from the mesh's messages.

Pure state: `FleetView.on_message(key, message, now_s)` and `on_token(key, alive, now_s)` feed
it; `rows(now_s)` gives one row per drone for the terminal (rich) or for a test. A contour
error function (the true field, in simulation) can be given to show the centre's distance
from the true contour.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from shared.keys import UnknownKeyError, parse_key
from shared.messages import FusedMeasurement, Health, Message, Mission, NavFix, SwarmState

LINK_LOST_AFTER_S = 1.5


@dataclass
class DroneRow:
    """Everything the view knows about one drone."""

    uas_id: str
    last_seen_s: float = 0.0
    mode: str = "?"
    armed: bool = False
    fix: str = "none"
    battery_fraction: float = -1.0
    east_m: float = 0.0
    north_m: float = 0.0
    up_m: float = 0.0
    sensors: set[str] = field(default_factory=set)
    rates_cps: dict[str, float] = field(default_factory=dict)
    neutron_cps: float = 0.0
    fused: int = 0
    agent: bool = False
    unhealthy: dict[str, str] = field(default_factory=dict)


@dataclass
class FleetView:
    fleet: str
    contour_error_m: Callable[[float, float], float] | None = None
    drones: dict[str, DroneRow] = field(default_factory=dict)
    swarm: SwarmState | None = None
    mission: Mission | None = None
    """The newest mission revision put on the mesh."""
    brains: set[str] = field(default_factory=set)

    def _drone(self, uas_id: str) -> DroneRow:
        return self.drones.setdefault(uas_id, DroneRow(uas_id))

    def on_message(self, key: str, message: Message, now_s: float) -> None:
        try:
            parsed = parse_key(key)
        except UnknownKeyError:
            return
        if parsed.fleet != self.fleet:
            return
        if isinstance(message, SwarmState):
            self.swarm = message
            return
        if isinstance(message, Mission):
            if self.mission is None or message.t_ns >= self.mission.t_ns:
                self.mission = message
            return
        if not parsed.uas:
            return
        drone = self._drone(parsed.uas)
        drone.last_seen_s = now_s
        if isinstance(message, NavFix):
            drone.mode, drone.armed, drone.fix = message.mode, message.armed, message.fix
            drone.battery_fraction = message.battery_fraction
            drone.east_m, drone.north_m, drone.up_m = message.east_m, message.north_m, message.up_m
        elif isinstance(message, FusedMeasurement):
            drone.fused += 1
            kind = message.sensor_id.split("-", 1)[0]
            drone.rates_cps[kind] = message.gross_rate_cps
            if kind == "clyc":
                drone.neutron_cps = message.neutron_rate_cps
        elif isinstance(message, Health):
            if message.status in ("degraded", "failed"):
                drone.unhealthy[message.service] = message.detail
            else:
                drone.unhealthy.pop(message.service, None)

    def on_token(self, key: str, alive: bool, now_s: float) -> None:
        try:
            parsed = parse_key(key)
        except UnknownKeyError:
            return
        if parsed.fleet != self.fleet:
            return
        if parsed.kind == "ground_service":
            (self.brains.add if alive else self.brains.discard)(parsed.service)
        elif parsed.kind == "sensor":
            drone = self._drone(parsed.uas)
            (drone.sensors.add if alive else drone.sensors.discard)(parsed.sensor)
        elif parsed.kind == "uas_alive":
            self._drone(parsed.uas).agent = alive

    def rows(self, now_s: float) -> list[dict[str, str]]:
        """One display row per drone, in id order."""
        out = []
        for uas_id in sorted(self.drones):
            d = self.drones[uas_id]
            age = now_s - d.last_seen_s
            link = "up" if age < LINK_LOST_AFTER_S else f"LOST {age:.0f}s"
            rates = " ".join(f"{k} {v:.0f}" for k, v in sorted(d.rates_cps.items()))
            out.append(
                {
                    "uas": uas_id,
                    "mode": f"{d.mode}{' armed' if d.armed else ''}",
                    "link": link,
                    "fix": d.fix,
                    "battery": f"{d.battery_fraction * 100:.0f}%"
                    if d.battery_fraction >= 0
                    else "?",
                    "position": f"{d.east_m:7.1f} {d.north_m:7.1f} {d.up_m:5.1f}",
                    "sensors": ",".join(sorted(d.sensors)) or "none",
                    "rates_cps": rates or "-",
                    "neutron_cps": f"{d.neutron_cps:.2f}",
                    "alarms": "; ".join(f"{s}: {m}" for s, m in sorted(d.unhealthy.items())),
                }
            )
        return out

    def summary(self) -> str:
        """The swarm line: mode, T_avg, error, spin, and the contour error when known (a
        survey: its lanes flown; a refinement: its orbit)."""
        s = self.swarm
        if s is None:
            return "swarm: waiting for the brain"
        if s.mode == "survey":
            return (
                f"swarm survey: {s.survey_lanes_done}/{s.survey_lanes_total} lanes flown, "
                f"members {len(s.members)}"
            )
        m = self.mission
        if s.mode == "refine" and m is not None and m.mode == "refine":
            return (
                f"swarm refine: orbit {m.refine_radius_m:.1f} m about ({m.refine_east_m:.1f}, "
                f"{m.refine_north_m:.1f}), T_avg {s.t_avg_cps:.0f} cps, members {len(s.members)}"
            )
        line = (
            f"swarm {s.mode}: T_avg {s.t_avg_cps:.0f} cps, e_s {s.error_cps:+.0f} cps, "
            f"spin {s.spin_rate_radps:.2f} rad/s, members {len(s.members)}"
        )
        centres = [(d.east_m, d.north_m) for d in self.drones.values()]
        if self.contour_error_m is not None and centres:
            cx = sum(c[0] for c in centres) / len(centres)
            cy = sum(c[1] for c in centres) / len(centres)
            line += f", contour error {self.contour_error_m(cx, cy):.2f} m"
        return line
