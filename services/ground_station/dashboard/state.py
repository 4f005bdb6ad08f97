"""What the dashboard shows, built from the mesh's messages and liveliness changes. Pure.

`DashboardState.on_message(key, message, now_ns)` and `on_liveliness(key, alive, now_ns)` feed
it (the ground station calls both through its observer hooks); `snapshot(now_ns)` returns the
whole state as plain JSON-ready data: the page's WebSocket pushes exactly this, and
`GET /api/state` returns it. Time only comes in as arguments (receive time, integer ns), so the
alarms (lost link, stale sensor, RTK lost, low battery, unplugged sensor) are testable without a
clock.

Bounded by construction: trails keep `TRAIL_POINTS` points per drone, the heat map at most
`HEAT_CELLS_MAX` cells (new cells beyond are counted, not kept), spectra are rebinned to at most
`SPECTRUM_BINS_MAX` bins in the snapshot, and the measurements kept for the live contour
estimate are the newest `CONTOUR_MEASUREMENTS_MAX`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from shared.keys import UnknownKeyError, parse_key
from shared.mapping.rate_map import follow_counts, is_sensor_kind
from shared.messages import (
    CountBatch,
    FusedMeasurement,
    Health,
    Message,
    Mission,
    NavFix,
    PeakReport,
    PsdSummary,
    SourceEstimates,
    Spectrum,
    SwarmCommand,
    SwarmState,
)

LINK_LOST_AFTER_S = 1.5
"""No message from a drone for this long: its link is lost (nav fixes arrive at 20 Hz)."""
SENSOR_STALE_AFTER_S = 3.0
"""A plugged sensor with no count batch for this long is stale (batches arrive at 10 Hz)."""
LOW_BATTERY_FRACTION = 0.2
RTK_FIXES = ("rtk_fixed", "rtk_float")
TRAIL_POINTS = 600
TRAIL_SPACING_NS = 250_000_000
"""One trail point per 0.25 s: 600 points are the last 2.5 minutes."""
HEAT_CELL_M = 1.0
HEAT_CELLS_MAX = 20_000
SPECTRUM_BINS_MAX = 512
CONTOUR_MEASUREMENTS_MAX = 200_000
RATE_BATCHES = 10
"""Rates shown are over a sensor's last 10 count batches (1 s at 10 Hz), weighted by live time:
one window's rate flickers (a CLYC window without dead-time counters has no live time)."""
INSECURE_NOTE = (
    "INSECURE MESH: no TLS, no access control, commands and missions unsigned — anyone on "
    "this network can command the fleet"
)
FOLLOWED_KIND = "czt"
"""The sensor kind whose rate the swarm follows and the heat map shows (the brain's T_m)."""


@dataclass
class SensorView:
    """One sensor of one drone: plug state from liveliness, rates and spectra from its streams."""

    sensor_id: str
    plugged: bool = False
    unplugged_ns: int | None = None
    last_counts_ns: int | None = None
    counts: deque[CountBatch] = field(default_factory=lambda: deque(maxlen=RATE_BATCHES))
    """The newest count batches."""
    spectrum: dict[str, Any] | None = None
    """The latest spectrum, rebinned once on arrival (`rebin_spectrum`)."""
    peaks: PeakReport | None = None
    psd: PsdSummary | None = None

    @property
    def kind(self) -> str:
        return self.sensor_id.split("-", 1)[0]


@dataclass
class DroneView:
    """One drone: link (receive time of its last message), nav, sensors, services, health."""

    uas_id: str
    last_message_ns: int | None = None
    agent_alive: bool = False
    services: set[str] = field(default_factory=set)
    fix: NavFix | None = None
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    last_trail_ns: int = 0
    sensors: dict[str, SensorView] = field(default_factory=dict)
    unhealthy: dict[str, str] = field(default_factory=dict)
    fused: int = 0

    def sensor(self, sensor_id: str) -> SensorView:
        return self.sensors.setdefault(sensor_id, SensorView(sensor_id))


@dataclass
class DashboardState:
    """The fleet as the operator sees it; every field is bounded (see the module docstring)."""

    fleet: str
    drones: dict[str, DroneView] = field(default_factory=dict)
    mission: Mission | None = None
    command: SwarmCommand | None = None
    swarm: SwarmState | None = None
    ground_services: set[str] = field(default_factory=set)
    heat: dict[tuple[int, int], list[float]] = field(default_factory=dict)
    """(i, j) cell of HEAT_CELL_M → [counts, live time s] of the followed rate, then
    [Σ dose·live time, live time with a dose] of the H*(10) rate (µSv/h)."""
    heat_cells_dropped: int = 0
    contour_lines_m: list[list[tuple[float, float]]] = field(default_factory=list)
    contour_t_ns: int | None = None
    followed: deque[FusedMeasurement] = field(
        default_factory=lambda: deque(maxlen=CONTOUR_MEASUREMENTS_MAX)
    )
    sources: SourceEstimates | None = None
    """The ground station's latest live source estimate (`rs/{f}/ground/sources`)."""
    revision: int = 0
    """Bumped by every change: the server pushes a snapshot only when it moved (or the clock
    made an age or an alarm change, which it checks once a second)."""
    ignored: int = 0
    """Messages or tokens of another fleet or of keys outside the layout."""
    secure: bool = False
    """The station is on the secure profile (mTLS, access control, signed missions): without
    it the page shows a banner that anyone on the network can command the fleet."""

    def _drone(self, uas_id: str) -> DroneView:
        return self.drones.setdefault(uas_id, DroneView(uas_id))

    # --- input -------------------------------------------------------------------------

    def on_message(self, key: str, message: Message, now_ns: int) -> None:
        """One message received at `now_ns` on `key`."""
        try:
            parsed = parse_key(key)
        except UnknownKeyError:
            self.ignored += 1
            return
        if parsed.fleet != self.fleet:
            self.ignored += 1
            return
        self.revision += 1
        if isinstance(message, Mission):
            self.mission = message
        elif isinstance(message, SwarmCommand):
            self.command = message
        elif isinstance(message, SwarmState):
            self.swarm = message
        elif isinstance(message, SourceEstimates):
            self.sources = message
        if not parsed.uas:
            return
        drone = self._drone(parsed.uas)
        drone.last_message_ns = now_ns
        if isinstance(message, NavFix):
            drone.fix = message
            if now_ns - drone.last_trail_ns >= TRAIL_SPACING_NS:
                drone.trail.append((message.east_m, message.north_m))
                drone.last_trail_ns = now_ns
        elif isinstance(message, CountBatch):
            sensor = drone.sensor(message.sensor_id)
            sensor.counts.append(message)
            sensor.last_counts_ns = now_ns
        elif isinstance(message, Spectrum):
            drone.sensor(message.sensor_id).spectrum = rebin_spectrum(message)
        elif isinstance(message, PeakReport):
            drone.sensor(message.sensor_id).peaks = message
        elif isinstance(message, PsdSummary):
            drone.sensor(message.sensor_id).psd = message
        elif isinstance(message, FusedMeasurement):
            drone.fused += 1
            self._add_followed(message)
        elif isinstance(message, Health):
            if message.status in ("degraded", "failed"):
                drone.unhealthy[message.service] = f"{message.status}: {message.detail}"
            else:
                drone.unhealthy.pop(message.service, None)

    def on_liveliness(self, key: str, alive: bool, now_ns: int) -> None:
        """A liveliness token appeared (`alive`) or went away at `now_ns`."""
        try:
            parsed = parse_key(key)
        except UnknownKeyError:
            self.ignored += 1
            return
        if parsed.fleet != self.fleet:
            self.ignored += 1
            return
        self.revision += 1
        if parsed.kind == "ground_service":
            (self.ground_services.add if alive else self.ground_services.discard)(parsed.service)
        elif parsed.kind == "uas_alive":
            self._drone(parsed.uas).agent_alive = alive
        elif parsed.kind == "service":
            services = self._drone(parsed.uas).services
            (services.add if alive else services.discard)(parsed.service)
        elif parsed.kind == "sensor":
            sensor = self._drone(parsed.uas).sensor(parsed.sensor)
            sensor.plugged = alive
            sensor.unplugged_ns = None if alive else now_ns

    def _add_followed(self, m: FusedMeasurement) -> None:
        """The heat map and the contour's input take the followed kind's usable windows."""
        roi = self.mission.roi if self.mission is not None else "gross"
        if not is_sensor_kind(m.sensor_id, FOLLOWED_KIND) or m.stale or m.live_time_s <= 0.0:
            return
        counts = follow_counts(m, roi)
        if counts is None:
            return
        self.followed.append(m)
        cell = (math.floor(m.east_m / HEAT_CELL_M), math.floor(m.north_m / HEAT_CELL_M))
        held = self.heat.get(cell)
        if held is None:
            if len(self.heat) >= HEAT_CELLS_MAX:
                self.heat_cells_dropped += 1
                return
            held = self.heat[cell] = [0.0, 0.0, 0.0, 0.0]
        held[0] += counts
        held[1] += m.live_time_s
        if m.dose_rate_usv_h >= 0.0:
            held[2] += m.dose_rate_usv_h * m.live_time_s
            held[3] += m.live_time_s

    def set_contour(self, lines_m: list[list[tuple[float, float]]], t_ns: int) -> None:
        """The contour estimated from `followed` (computed off the loop by the server)."""
        self.contour_lines_m, self.contour_t_ns = lines_m, t_ns
        self.revision += 1

    # --- output ------------------------------------------------------------------------

    def snapshot(self, now_ns: int) -> dict[str, Any]:
        """The whole state as JSON-ready data (what `/api/state` and the WebSocket send)."""
        return {
            "fleet": self.fleet,
            "t_ns": now_ns,
            "security": {"secure": self.secure, "note": "" if self.secure else INSECURE_NOTE},
            "revision": self.revision,
            "mission": _mission(self.mission),
            "swarm": _swarm(self.command, self.swarm),
            "ground_services": sorted(self.ground_services),
            "uas": [self._uas(self.drones[u], now_ns) for u in sorted(self.drones)],
            "heat_map": {
                "cell_m": HEAT_CELL_M,
                "kind": FOLLOWED_KIND,
                "roi": self.mission.roi if self.mission else "gross",
                "cells": [
                    [
                        round((i + 0.5) * HEAT_CELL_M, 2),
                        round((j + 0.5) * HEAT_CELL_M, 2),
                        round(c / t, 3),
                        round(d / td, 6) if td > 0.0 else None,
                    ]
                    for (i, j), (c, t, d, td) in self.heat.items()
                    if t > 0.0
                ],
                "cells_dropped": self.heat_cells_dropped,
            },
            "contour": {
                "level_cps": self.mission.contour_cps if self.mission else None,
                "lines_m": self.contour_lines_m,
                "t_ns": self.contour_t_ns,
                "n_measurements": len(self.followed),
                "estimated_from": "fused measurements (kernel map, docs/fleet.md)",
            },
            "sources": _sources(self.sources, now_ns),
            "dose_calibration": self._has_dose(),
        }

    def _has_dose(self) -> bool:
        """Whether any sensor reports a dose rate (the page offers µSv/h only then)."""
        if any(held[3] > 0.0 for held in self.heat.values()):
            return True
        sensors = (s for d in self.drones.values() for s in d.sensors.values())
        return any(_dose(s.counts) is not None for s in sensors)

    def alarms(self, drone: DroneView, now_ns: int) -> list[dict[str, str]]:
        """What needs the operator's eye on this drone, most severe first."""
        out: list[dict[str, str]] = []
        age_s = _age_s(drone.last_message_ns, now_ns)
        if age_s is None or age_s >= LINK_LOST_AFTER_S:
            text = "no message yet" if age_s is None else f"no message for {age_s:.1f} s"
            out.append({"kind": "link_lost", "text": f"link lost: {text}"})
        for sensor_id in sorted(drone.sensors):
            sensor = drone.sensors[sensor_id]
            if not sensor.plugged:
                out.append({"kind": "sensor_unplugged", "text": f"{sensor_id} unplugged"})
                continue
            stale_s = _age_s(sensor.last_counts_ns, now_ns)
            if stale_s is not None and stale_s >= SENSOR_STALE_AFTER_S:
                out.append(
                    {"kind": "sensor_stale", "text": f"{sensor_id}: no counts for {stale_s:.0f} s"}
                )
        if drone.fix is not None and drone.fix.fix not in RTK_FIXES:
            out.append({"kind": "rtk_lost", "text": f"RTK lost (fix {drone.fix.fix})"})
        fix = drone.fix
        if fix is not None and 0.0 <= fix.battery_fraction < LOW_BATTERY_FRACTION:
            out.append(
                {"kind": "low_battery", "text": f"battery {fix.battery_fraction * 100:.0f} %"}
            )
        for service in sorted(drone.unhealthy):
            out.append(
                {"kind": "service_unhealthy", "text": f"{service} {drone.unhealthy[service]}"}
            )
        return out

    def _uas(self, d: DroneView, now_ns: int) -> dict[str, Any]:
        age_s = _age_s(d.last_message_ns, now_ns)
        fix = d.fix
        sensors = [d.sensors[s] for s in sorted(d.sensors)]
        rates = {
            s.kind: round(_weighted(s.counts, lambda c: c.gross_rate_cps), 3)
            for s in d.sensors.values()
            if s.plugged and s.counts
        }
        return {
            "id": d.uas_id,
            "link": "up" if age_s is not None and age_s < LINK_LOST_AFTER_S else "lost",
            "last_message_age_s": None if age_s is None else round(age_s, 3),
            "agent": d.agent_alive,
            "services": sorted(d.services),
            "position": None
            if fix is None
            else {
                "east_m": round(fix.east_m, 3),
                "north_m": round(fix.north_m, 3),
                "up_m": round(fix.up_m, 3),
                "lat_deg": fix.lat_deg,
                "lon_deg": fix.lon_deg,
                "yaw_rad": round(fix.yaw_rad, 4),
            },
            "fix": fix.fix if fix else "none",
            "h_acc_m": fix.h_acc_m if fix else None,
            "battery": None
            if fix is None or fix.battery_fraction < 0
            else {"fraction": round(fix.battery_fraction, 4), "voltage_v": fix.battery_v},
            "mode": fix.mode if fix else "",
            "armed": fix.armed if fix else False,
            "trail_m": [[round(e, 2), round(n, 2)] for e, n in d.trail],
            "sensors": [_sensor(s, now_ns) for s in sensors if s.plugged],
            "unplugged_sensors": [_sensor(s, now_ns) for s in sensors if not s.plugged],
            "rates": rates,
            "dose_rate_usv_h": next(
                (v for s in sensors if s.plugged and (v := _dose(s.counts)) is not None), None
            ),
            "fused": d.fused,
            "alarms": self.alarms(d, now_ns),
        }


DOSE_METHOD = "H*(10), G(E) spectrum-to-dose (ICRP 74), docs/dose.md"


def _dose(batches: deque[CountBatch]) -> float | None:
    """Live-time weighted H*(10) rate (µSv/h) of the batches that carry one, else None."""
    with_dose = [b for b in batches if b.dose_rate_usv_h >= 0.0]
    live = sum(b.live_time_s for b in with_dose)
    if not with_dose or live <= 0.0:
        return None
    return round(sum(b.dose_rate_usv_h * b.live_time_s for b in with_dose) / live, 6)


def _age_s(then_ns: int | None, now_ns: int) -> float | None:
    return None if then_ns is None else max(0.0, (now_ns - then_ns) / 1e9)


def _mission(m: Mission | None) -> dict[str, Any] | None:
    if m is None:
        return None
    g = m.geofence
    return {
        "mission_id": m.mission_id,
        "mode": m.mode,
        "roi": m.roi,
        "contour_cps": m.contour_cps,
        "altitude_m": m.altitude_m,
        "datum": {"lat_deg": m.datum_lat_deg, "lon_deg": m.datum_lon_deg, "alt_m": m.datum_alt_m},
        "geofence": {
            "min_east_m": g.min_east_m,
            "min_north_m": g.min_north_m,
            "max_east_m": g.max_east_m,
            "max_north_m": g.max_north_m,
            "max_up_m": g.max_up_m,
        },
        "survey": _survey_area(m),
    }


def _survey_area(m: Mission) -> dict[str, Any] | None:
    """The survey's area while a survey flies, or is paused or aborted (the plan keeps its
    area fields when edited to another mode: a seek or contour mission shows none)."""
    if m.line_spacing_m <= 0.0 or m.mode in ("seek", "contour"):
        return None
    return {
        "area_min_m": list(m.area_min_m),
        "area_max_m": list(m.area_max_m),
        "line_spacing_m": m.line_spacing_m,
    }


def _swarm(cmd: SwarmCommand | None, state: SwarmState | None) -> dict[str, Any]:
    out: dict[str, Any] = {"command": None, "state": None}
    if cmd is not None:
        out["command"] = {
            "mode": cmd.mode,
            "center_m": [round(cmd.center_east_m, 3), round(cmd.center_north_m, 3)],
            "heading_rad": round(cmd.heading_rad, 4),
            "radius_m": cmd.radius_m,
            "spin_rate_radps": round(cmd.spin_rate_radps, 4),
            "brain_id": cmd.brain_id,
            "slots": [slot.uas_id for slot in cmd.slots],
        }
    if state is not None:
        source = state.source
        out["state"] = {
            "mode": state.mode,
            "members": list(state.members),
            "t_avg_cps": round(state.t_avg_cps, 3),
            "error_cps": round(state.error_cps, 3),
            "heading_rad": round(state.heading_rad, 4),
            "gradient_cps_per_m": [
                round(state.grad_east_cps_per_m, 4),
                round(state.grad_north_cps_per_m, 4),
            ],
            "on_contour": state.on_contour,
            "estimator": state.estimator,
            "survey": _survey_progress(state),
            "source": None
            if source is None
            else {"east_m": source.east_m, "north_m": source.north_m, "unc_m": source.unc_m},
        }
    return out


def _survey_progress(state: SwarmState) -> dict[str, int] | None:
    """Lanes flown of all, from the brain's state while it flies a survey or holds one."""
    if state.mode != "survey" and state.survey_lanes_total == 0:
        return None
    return {"lanes_done": state.survey_lanes_done, "lanes_total": state.survey_lanes_total}


def _sources(estimates: SourceEstimates | None, now_ns: int) -> dict[str, Any] | None:
    """The live source estimate: every channel's sources (the products' marked `reported`)."""
    if estimates is None:
        return None
    return {
        "t_ns": estimates.t_ns,
        "seq": estimates.seq,
        "n_measurements": estimates.n_measurements,
        "compute_ms": round(estimates.compute_ms, 1),
        "sources": [
            {
                "channel": s.channel,
                "nuclide": s.nuclide,
                "east_m": round(s.east_m, 3),
                "north_m": round(s.north_m, 3),
                "strength_cps_at_1m": s.strength_cps_at_1m,
                "strength_unc": s.strength_unc,
                "activity_MBq": s.activity_MBq,
                "dose_uSv_h_at_1m": s.dose_uSv_h_at_1m,
                "ellipse_95": {
                    "major_m": s.ellipse_95.major_m,
                    "minor_m": s.ellipse_95.minor_m,
                    "angle_deg": s.ellipse_95.angle_deg,
                },
                "open": s.open,
                "flags": list(s.flags),
                "reported": s.reported,
            }
            for s in estimates.sources
        ],
        "channels": [
            {"channel": c.channel, "status": c.status, "message": c.message, "n_used": c.n_used}
            for c in estimates.channels
        ],
    }


def _weighted(batches: deque[CountBatch], rate: Callable[[CountBatch], float]) -> float:
    """Live-time weighted mean of a rate over batches: Σ r·t / Σ t (= Σ counts / Σ t)."""
    live = sum(b.live_time_s for b in batches)
    return sum(rate(b) * b.live_time_s for b in batches) / live if live > 0.0 else 0.0


def _roi_rates(batches: deque[CountBatch]) -> dict[str, float]:
    """Per ROI, Σ counts / Σ live time over the batches that carry it."""
    totals: dict[str, list[float]] = {}
    for b in batches:
        for r in b.rois:
            held = totals.setdefault(r.name, [0.0, 0.0])
            held[0] += r.rate_cps * b.live_time_s
            held[1] += b.live_time_s
    return {n: round(c / t, 3) if t > 0.0 else 0.0 for n, (c, t) in sorted(totals.items())}


def _sensor(s: SensorView, now_ns: int) -> dict[str, Any]:
    c = s.counts
    out: dict[str, Any] = {
        "id": s.sensor_id,
        "kind": s.kind,
        "plugged": s.plugged,
        "last_counts_age_s": None
        if s.last_counts_ns is None
        else round(_age_s(s.last_counts_ns, now_ns) or 0.0, 3),
        "rates_cps": None
        if not c
        else {
            "gross": round(_weighted(c, lambda b: b.gross_rate_cps), 3),
            "gamma": round(_weighted(c, lambda b: b.gamma_rate_cps), 3),
            "neutron": round(_weighted(c, lambda b: b.neutron_rate_cps), 4),
            "rois": _roi_rates(c),
            "batches": len(c),
            "live_time_s": round(sum(b.live_time_s for b in c), 4),
        },
        "dose_calibration": None if _dose(c) is None else DOSE_METHOD,
        "dose_rate_usv_h": _dose(c),
        "spectrum": s.spectrum,
        "peaks": None
        if s.peaks is None
        else [
            {
                "energy_keV": round(p.energy_keV, 2),
                "fwhm_keV": round(p.fwhm_keV, 2),
                "net_area": round(p.net_area, 1),
                "significance": round(p.significance, 2),
            }
            for p in s.peaks.peaks
        ],
        "nuclides": None
        if s.peaks is None
        else [
            {"name": n.name, "confidence": round(n.confidence, 2), "lines_keV": n.lines_keV}
            for n in s.peaks.nuclides
        ],
        "psd": None
        if s.psd is None
        else {
            "fom": round(s.psd.fom, 3),
            "fom_unc": round(s.psd.fom_unc, 3),
            "neutrons": s.psd.neutrons,
            "gammas": s.psd.gammas,
            "neutron_fraction": round(s.psd.neutron_fraction, 5),
        },
    }
    return out


def rebin_spectrum(spectrum: Spectrum, max_bins: int = SPECTRUM_BINS_MAX) -> dict[str, Any]:
    """The spectrum summed into at most `max_bins` bins of `bin_channels` channels each.

    The browser draws it on a log scale; 512 bins are finer than the screen and keep a 4096
    channel CZT spectrum from making the snapshot 8× larger. Bin k starts at channel
    k·bin_channels; its energy is the polynomial `energy_cal_keV` (E(ch) = Σ c_k ch^k) of
    that, computed by the page (an empty calibration: the axis is in channels).
    """
    counts = spectrum.counts
    n = len(counts)
    factor = max(1, math.ceil(n / max_bins))
    return {
        "t_ns": spectrum.t_ns,
        "live_time_s": round(spectrum.live_time_s, 3),
        "real_time_s": round(spectrum.real_time_s, 3),
        "channels": n,
        "bin_channels": factor,
        "counts": [sum(counts[i : i + factor]) for i in range(0, n, factor)],
        "energy_cal_keV": list(spectrum.energy_cal_keV),
    }
