"""A drone's preflight go / no-go: what its agent observed in, one verdict per check out. Pure.

No I/O and no clock: the agent gathers `PreflightInputs` (the mesh, the autopilot, the files)
and `evaluate` turns them into `PreflightCheck`s, each `go`, `warn` (fly, but look) or `no-go`
(do not start) with its reason. The thresholds are `PreflightLimits`; why each is where it is
is said next to it. The checks, in order:

    services     every expected onboard service holds its token and reports ok health
    sensor:KIND  each expected sensor plugged, calibrated, counting at a plausible rate
    nav          RTK fix (fixed go, float warn, else no-go) and horizontal accuracy
    clock        companion-to-GNSS offset known (TIMESYNC), its bound, its size
    autopilot    heartbeat fresh, mode, armed state
    battery      remaining % and voltage against the mission's reserve
    home         launch point inside the mission's geofence (with a margin)
    certificate  days to expiry of the drone's certificate (secure mesh)
    disk         free space for the fused store
    ground       round trip to the ground (the mission queryable) through the radio link
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from shared.messages import Geofence, PreflightCheck, PreflightVerdict

RANK: dict[PreflightVerdict, int] = {"go": 0, "warn": 1, "no-go": 2}


@dataclass(frozen=True)
class PreflightLimits:
    health_stale_s: float = 3.0
    """Health is published every second: three missed ones mean the service is stuck."""
    counts_window_s: float = 5.0
    """Rates are judged over the count batches of the last 5 s."""
    min_rate_cps: float = 0.1
    """A live detector sees background (a 1 cm³ CZT 1–5 cps): nothing in 5 s is a dead one."""
    max_rate_cps: float = 2.0e5
    """Above this a GR1 / eMorpho is saturating (dead time dominates)."""
    min_live_fraction: float = 0.8
    """Below 80 % live time the dead-time correction dominates the rate."""
    h_acc_warn_m: float = 0.05
    h_acc_nogo_m: float = 0.5
    """The contour is held to decimetres: fixed RTK is ~1–2 cm, float tens of cm."""
    fix_stale_s: float = 1.0
    clock_unc_warn_ms: float = 10.0
    clock_unc_nogo_ms: float = 50.0
    """1 cm of geotag error per 10 ms at 1 m/s: the bound of the measured offset matters."""
    clock_offset_warn_s: float = 1.0
    """A larger offset is corrected, but a companion clock that far from GNSS is not synced."""
    heartbeat_stale_s: float = 3.0
    battery_warn_margin: float = 0.2
    """Warn when less than the reserve plus 20 points remains: a short flight only."""
    fence_margin_m: float = 2.0
    cert_warn_days: float = 30.0
    cert_nogo_days: float = 1.0
    disk_warn_bytes: int = 500_000_000
    disk_nogo_bytes: int = 50_000_000
    """The fused store grows ~15 MB per flight hour (two sensors at 10 Hz)."""
    rtt_warn_s: float = 0.2
    rtt_nogo_s: float = 1.0
    rtt_stale_s: float = 10.0


@dataclass(frozen=True)
class HealthSeen:
    """The latest health of one onboard service and when it arrived."""

    status: str
    detail: str
    received_ns: int


@dataclass(frozen=True)
class SensorSeen:
    """One plugged sensor: calibration from its info (None: not known yet), recent counts."""

    sensor_id: str
    calibrated: bool | None = None
    counts: int = 0
    live_time_s: float = 0.0
    real_time_s: float = 0.0

    @property
    def kind(self) -> str:
        return self.sensor_id.split("-", 1)[0]


@dataclass(frozen=True)
class NavSeen:
    fix: str
    h_acc_m: float
    received_ns: int
    east_m: float
    north_m: float


@dataclass(frozen=True)
class AutopilotSeen:
    heartbeat_ns: int | None
    mode: str = ""
    armed: bool = False
    battery_fraction: float = -1.0
    battery_v: float = 0.0
    flying: bool = False
    """Our own flight phase: armed in flight is expected, armed on the ground is not."""


@dataclass(frozen=True)
class PreflightInputs:
    now_ns: int
    expected_services: Sequence[str]
    services_up: frozenset[str]
    health: Mapping[str, HealthSeen]
    expected_sensor_kinds: Sequence[str]
    sensors: Mapping[str, SensorSeen]
    nav: NavSeen | None
    clock_offset_ns: int
    clock_offset_unc_ns: int
    """0 = no TIMESYNC answer yet (unknown)."""
    autopilot: AutopilotSeen
    home_enu_m: tuple[float, float] | None
    geofence: Geofence | None
    battery_reserve_fraction: float
    cert_days_left: float | None
    """None: plain mesh, no certificate."""
    free_disk_bytes: int | None
    """None: the store's directory could not be examined."""
    ground_rtt_s: float | None
    ground_rtt_age_s: float | None
    """None: no probe answered yet."""
    disk_path: str = ""
    notes: Mapping[str, str] = field(default_factory=dict)
    """Extra reasons by check (e.g. why a value is unknown)."""


def overall(checks: Sequence[PreflightCheck]) -> PreflightVerdict:
    """The worst verdict; no checks at all is no-go (nothing was shown to be ready)."""
    if not checks:
        return "no-go"
    return max((c.verdict for c in checks), key=RANK.__getitem__)


def evaluate(inp: PreflightInputs, limits: PreflightLimits | None = None) -> list[PreflightCheck]:
    """Every check, in the order of the module docstring."""
    lim = limits or PreflightLimits()
    checks = [_services(inp, lim)]
    checks += _sensors(inp, lim)
    checks += [
        _nav(inp, lim),
        _clock(inp, lim),
        _autopilot(inp, lim),
        _battery(inp, lim),
        _home(inp, lim),
        _certificate(inp, lim),
        _disk(inp, lim),
        _ground(inp, lim),
    ]
    return checks


def _check(name: str, verdict: PreflightVerdict, reason: str = "") -> PreflightCheck:
    return PreflightCheck(name=name, verdict=verdict, reason=reason[:1024])


def _worst(name: str, parts: list[tuple[PreflightVerdict, str]], ok: str) -> PreflightCheck:
    bad = [(v, r) for v, r in parts if v != "go"]
    if not bad:
        return _check(name, "go", ok)
    verdict = max((v for v, _ in bad), key=RANK.__getitem__)
    return _check(name, verdict, "; ".join(r for _, r in bad))


def _services(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    parts: list[tuple[PreflightVerdict, str]] = []
    for name in inp.expected_services:
        seen = inp.health.get(name)
        if name not in inp.services_up:
            parts.append(("no-go", f"{name} is not running"))
        elif seen is None:
            parts.append(("no-go", f"{name}: no health yet"))
        elif (inp.now_ns - seen.received_ns) * 1e-9 > lim.health_stale_s:
            age = (inp.now_ns - seen.received_ns) * 1e-9
            parts.append(("no-go", f"{name}: no health for {age:.0f} s"))
        elif seen.status == "failed":
            parts.append(("no-go", f"{name} failed: {seen.detail}"))
        elif seen.status != "ok":
            parts.append(("warn", f"{name} {seen.status}: {seen.detail}"))
    return _worst("services", parts, f"{len(inp.expected_services)} services ok")


def _sensors(inp: PreflightInputs, lim: PreflightLimits) -> list[PreflightCheck]:
    out = []
    for kind in inp.expected_sensor_kinds:
        name = f"sensor:{kind}"
        plugged = [s for s in inp.sensors.values() if s.kind == kind]
        if not plugged:
            out.append(_check(name, "no-go", f"no {kind} sensor plugged"))
            continue
        parts: list[tuple[PreflightVerdict, str]] = []
        rates = []
        for s in sorted(plugged, key=lambda s: s.sensor_id):
            if s.calibrated is None:
                parts.append(("warn", f"{s.sensor_id}: calibration not known yet"))
            elif not s.calibrated:
                parts.append(("no-go", f"{s.sensor_id}: no energy calibration"))
            if s.real_time_s <= 0.0:
                parts.append(("no-go", f"{s.sensor_id}: no count batches"))
                continue
            rate = s.counts / s.live_time_s if s.live_time_s > 0 else 0.0
            rates.append(f"{s.sensor_id} {rate:.3g} cps")
            live_fraction = s.live_time_s / s.real_time_s
            if s.counts == 0 or rate < lim.min_rate_cps:
                what = f"{s.counts} counts in {s.real_time_s:.1f} s"
                parts.append(("no-go", f"{s.sensor_id}: not counting ({what})"))
            elif rate > lim.max_rate_cps or live_fraction < lim.min_live_fraction:
                parts.append(
                    ("warn", f"{s.sensor_id}: {rate:.3g} cps, live {live_fraction:.0%}: saturating")
                )
        out.append(_worst(name, parts, ", ".join(rates)))
    return out


def _nav(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    nav = inp.nav
    if nav is None:
        return _check("nav", "no-go", "no position fix from the autopilot")
    age = (inp.now_ns - nav.received_ns) * 1e-9
    if age > lim.fix_stale_s:
        return _check("nav", "no-go", f"no fix for {age:.1f} s")
    text = f"{nav.fix}, ±{nav.h_acc_m:.3g} m"
    parts: list[tuple[PreflightVerdict, str]] = []
    if nav.fix == "rtk_float":
        parts.append(("warn", f"RTK float ({text})"))
    elif nav.fix != "rtk_fixed":
        parts.append(("no-go", f"no RTK ({text})"))
    if nav.h_acc_m > lim.h_acc_nogo_m:
        parts.append(("no-go", f"horizontal accuracy {nav.h_acc_m:.3g} m"))
    elif nav.h_acc_m > lim.h_acc_warn_m:
        parts.append(("warn", f"horizontal accuracy {nav.h_acc_m:.3g} m"))
    return _worst("nav", parts, text)


def _clock(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    if inp.clock_offset_unc_ns <= 0:
        return _check("clock", "no-go", "offset to GNSS time not measured (no TIMESYNC answer)")
    unc_ms = inp.clock_offset_unc_ns * 1e-6
    offset_s = inp.clock_offset_ns * 1e-9
    text = f"offset {offset_s * 1e3:+.1f} ms ±{unc_ms:.1f} ms"
    parts: list[tuple[PreflightVerdict, str]] = []
    if unc_ms > lim.clock_unc_nogo_ms:
        parts.append(("no-go", f"{text}: bound above {lim.clock_unc_nogo_ms:g} ms"))
    elif unc_ms > lim.clock_unc_warn_ms:
        parts.append(("warn", f"{text}: bound above {lim.clock_unc_warn_ms:g} ms"))
    if abs(offset_s) > lim.clock_offset_warn_s:
        parts.append(("warn", f"{text}: companion clock not disciplined to GNSS"))
    return _worst("clock", parts, text)


def _autopilot(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    ap = inp.autopilot
    if ap.heartbeat_ns is None:
        return _check("autopilot", "no-go", "no heartbeat")
    age = (inp.now_ns - ap.heartbeat_ns) * 1e-9
    if age > lim.heartbeat_stale_s:
        return _check("autopilot", "no-go", f"no heartbeat for {age:.1f} s")
    text = f"{ap.mode or '?'}, {'armed' if ap.armed else 'disarmed'}"
    if ap.armed and not ap.flying:
        return _check("autopilot", "warn", f"{text}: armed before the flight")
    return _check("autopilot", "go", text)


def _battery(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    ap, reserve = inp.autopilot, inp.battery_reserve_fraction
    if ap.battery_fraction < 0.0:
        volts = f" ({ap.battery_v:.1f} V)" if ap.battery_v > 0 else ""
        return _check("battery", "warn", f"remaining charge not reported{volts}")
    text = (
        f"{ap.battery_fraction * 100:.0f} %, {ap.battery_v:.1f} V (reserve {reserve * 100:.0f} %)"
    )
    if ap.battery_fraction < reserve:
        return _check("battery", "no-go", f"{text}: below the reserve")
    if ap.battery_fraction < reserve + lim.battery_warn_margin:
        return _check("battery", "warn", f"{text}: a short flight only")
    return _check("battery", "go", text)


def _home(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    fence, home = inp.geofence, inp.home_enu_m
    if fence is None:
        return _check("home", "no-go", "no mission geofence")
    if home is None:
        return _check("home", "no-go", "home position unknown (no fix)")
    e, n = home
    margin = min(
        e - fence.min_east_m, fence.max_east_m - e, n - fence.min_north_m, fence.max_north_m - n
    )
    text = f"home ({e:.1f}, {n:.1f}) m"
    if margin < 0.0:
        return _check("home", "no-go", f"{text} outside the geofence by {-margin:.1f} m")
    if margin < lim.fence_margin_m:
        return _check("home", "warn", f"{text} {margin:.1f} m inside the geofence edge")
    return _check("home", "go", f"{text} inside the geofence")


def _certificate(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    days = inp.cert_days_left
    if days is None:
        note = inp.notes.get("certificate", "plain mesh: no certificate")
        return _check("certificate", "warn", note)
    if days < lim.cert_nogo_days:
        what = "expired" if days < 0 else f"expires in {days * 24:.0f} h"
        return _check("certificate", "no-go", what)
    if days < lim.cert_warn_days:
        return _check("certificate", "warn", f"expires in {days:.0f} days")
    return _check("certificate", "go", f"{days:.0f} days left")


def _disk(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    free = inp.free_disk_bytes
    where = f" at {inp.disk_path}" if inp.disk_path else ""
    if free is None:
        return _check("disk", "no-go", inp.notes.get("disk", f"free space unknown{where}"))
    text = f"{free / 1e6:.0f} MB free{where}"
    if free < lim.disk_nogo_bytes:
        return _check("disk", "no-go", text)
    if free < lim.disk_warn_bytes:
        return _check("disk", "warn", text)
    return _check("disk", "go", text)


def _ground(inp: PreflightInputs, lim: PreflightLimits) -> PreflightCheck:
    rtt, age = inp.ground_rtt_s, inp.ground_rtt_age_s
    if rtt is None or age is None:
        return _check("ground", "no-go", "the ground did not answer")
    if age > lim.rtt_stale_s:
        return _check("ground", "no-go", f"the ground has not answered for {age:.0f} s")
    text = f"round trip {rtt * 1e3:.0f} ms"
    if rtt > lim.rtt_nogo_s:
        return _check("ground", "no-go", text)
    if rtt > lim.rtt_warn_s:
        return _check("ground", "warn", text)
    return _check("ground", "go", text)
