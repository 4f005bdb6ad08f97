"""Scenario files for `radswarm sim run`: TOML decoded strictly into msgspec Structs.

Why Structs with `forbid_unknown_fields`: a misspelt key (`contour_cp = 500`) must fail loudly
with the key and the file named, not silently fall back to a default. Each top-level section is
one field of `Scenario`, so adding a section later (`[neutron]`, `[[plug_events]]`) is adding
one field with a default. The format is documented in docs/swarm.md.
"""

from __future__ import annotations

import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

from shared.config import ConfigError, loads_bounded, read_text
from shared.geo import Datum
from shared.messages import Geofence, Mission
from shared.radiation_field import BoxObstacle, Field, FieldError, GridField, PointSource
from shared.swarm.config import ControllerConfig, Direction, Estimator
from shared.swarm.types import Mode

Positive = Annotated[float, Meta(gt=0.0, le=1e12)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1e12)]
Coord = Annotated[float, Meta(ge=-1e6, le=1e6)]
Point = tuple[Coord, Coord]
Speed = Annotated[float, Meta(ge=-100.0, le=100.0)]


class ScenarioError(ValueError):
    """A scenario file is unreadable or invalid; the message names the file and the key."""


class _Section(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """Base of every section: strict keys, keyword construction."""


class SourceSpec(_Section):
    position_m: Point
    strength_cps_at_1m: Positive
    velocity_mps: tuple[Speed, Speed] = (0.0, 0.0)
    nuclide: str = "Cs137"
    """A key of the line library (`shared/spectra/data/lines.json`), e.g. "Co60"."""

    def __post_init__(self) -> None:
        from shared.spectra.library import load_library

        known = load_library().names
        if self.nuclide not in known:
            raise ValueError(f"nuclide {self.nuclide!r} is not in the line library")


class ObstacleSpec(_Section):
    min_m: Point
    max_m: Point
    mu_per_m: NonNegative

    def __post_init__(self) -> None:
        if not (self.min_m[0] < self.max_m[0] and self.min_m[1] < self.max_m[1]):
            raise ValueError(f"obstacle min_m {self.min_m} must be below max_m {self.max_m}")


class FieldSpec(_Section):
    background_cps: NonNegative = 0.0
    air_mu_per_m: NonNegative = 0.0093
    grid: str | None = None
    sources: list[SourceSpec] = []
    obstacles: list[ObstacleSpec] = []


class UasSpec(_Section):
    """One drone's own settings (`[[swarm.uas]]`, by index like `[[plug_events]]`)."""

    index: Annotated[int, Meta(ge=0, le=63)]
    battery_capacity_wh: Positive | None = None
    """This drone's battery capacity; `[swarm] battery_capacity_wh` when unset."""
    battery_fraction: Annotated[float, Meta(ge=0.0, le=1.0)] = 1.0
    """Charge at the start (1 = full)."""


class SwarmSpec(_Section):
    n_uas: Annotated[int, Meta(ge=1, le=64)]
    radius_m: Positive
    start_center_m: Point
    max_speed_mps: Positive = 2.0
    max_accel_mps2: Positive = 2.0  # vehicle limit in the double integrator
    estimator: Estimator = "lsq"
    spin_min_radps: NonNegative = 0.05
    spin_max_radps: NonNegative = 0.3
    spin_direction: Direction = 1
    geofence_min_m: Point | None = None
    geofence_max_m: Point | None = None
    control_rate_hz: Annotated[float, Meta(gt=0.0, le=1000.0)] = 10.0
    lose_uas_at_s: NonNegative | None = None  # drop the last member at this time (robustness)
    join_uas_at_s: NonNegative | None = None
    """The last member joins at this time: it waits where it starts until then, or, with
    `lose_uas_at_s` before it, comes back then after it was lost (the fast simulator)."""
    battery_capacity_wh: Positive = 100.0
    """Every emulated drone's battery (the fleet run's autopilots): 20 min of hover at 300 W."""
    uas: list[UasSpec] = []

    def __post_init__(self) -> None:
        indices = [u.index for u in self.uas]
        if len(set(indices)) != len(indices):
            raise ValueError("[[swarm.uas]] lists a drone index twice")
        lose, join = self.lose_uas_at_s, self.join_uas_at_s
        if lose is not None and join is not None and join <= lose:
            raise ValueError(
                f"join_uas_at_s {join} must come after lose_uas_at_s {lose} (a lost drone back)"
            )
        if join is not None and self.n_uas < 2:
            raise ValueError("join_uas_at_s needs n_uas >= 2 (someone must fly before it joins)")

    def uas_spec(self, index: int) -> UasSpec | None:
        """The `[[swarm.uas]]` entry of drone `index`, if any."""
        return next((u for u in self.uas if u.index == index), None)


class MissionSpec(_Section):
    mode: Mode | Literal["survey"]
    contour_cps: Positive | None = None
    spin_rate_radps: Annotated[float, Meta(ge=-10.0, le=10.0)] | None = None
    contour_direction: Direction = 1
    area_min_m: Point | None = None  # survey: the rectangle's south-west corner
    area_max_m: Point | None = None  # survey: its north-east corner
    line_spacing_m: Annotated[float, Meta(ge=0.1, le=1e4)] | None = None  # survey lanes
    battery_reserve_fraction: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.2
    """A drone whose battery falls below this returns to launch on its own (the fleet run)."""
    refine_s: Annotated[float, Meta(ge=0.0, le=86400.0)] = 0.0
    """Spare flight time after the mission (a contour after `duration_s`, a survey once its
    lanes are flown), spent orbiting the least certain source estimate (docs/localization.md)."""
    refine_orbit_cps: Annotated[float, Meta(gt=0.0, le=1e7)] = 5000.0
    """Gross counts/s the refined source alone should give on the orbit (sets its radius)."""

    def __post_init__(self) -> None:
        if self.mode == "contour" and self.contour_cps is None:
            raise ValueError("mission mode 'contour' requires contour_cps")
        if self.mode == "survey":
            from shared.swarm.survey import SurveyError, plan_lanes

            if None in (self.area_min_m, self.area_max_m, self.line_spacing_m):
                raise ValueError(
                    "mission mode 'survey' requires area_min_m, area_max_m and line_spacing_m"
                )
            try:
                plan_lanes(self.area_min_m, self.area_max_m, self.line_spacing_m)  # type: ignore[arg-type]
            except SurveyError as exc:
                raise ValueError(str(exc)) from exc


class SensorSpec(_Section):
    model: Literal["poisson", "radius_jitter"] = "poisson"
    window_s: Positive = 0.5
    jitter_m: NonNegative = 2.5


class NeutronSourceSpec(_Section):
    position_m: Point
    strength_cps_at_1m: Positive
    """Thermal-neutron counts/s a CLYC would record at 1 m."""


class NeutronSpec(_Section):
    """Optional neutron term for the fleet's CLYC sensors (1/R², air-attenuated)."""

    background_cps: NonNegative = 0.01
    air_mu_per_m: NonNegative = 0.01
    sources: list[NeutronSourceSpec] = []
    clyc_gamma_scale: Positive = 3.0
    """CLYC gamma counts per CZT count in the same field (larger crystal)."""


class PlugEventSpec(_Section):
    """Unplug or replug one drone's sensor at a given time (hot-swap in the fleet run)."""

    t_s: NonNegative
    uas: Annotated[int, Meta(ge=0, le=63)]
    sensor: Literal["czt", "clyc"]
    action: Literal["unplug", "plug"]


class Scenario(_Section):
    duration_s: Positive
    field: FieldSpec
    swarm: SwarmSpec
    mission: MissionSpec
    seed: Annotated[int, Meta(ge=0)] = 0
    dt_s: Annotated[float, Meta(gt=0.0, le=1.0)] = 0.05
    sensor: SensorSpec = SensorSpec()
    controller: dict[str, Any] = {}  # any further ControllerConfig key (tuning, experiments)
    neutron: NeutronSpec | None = None  # the fleet run's CLYC neutron term
    plug_events: list[PlugEventSpec] = []  # the fleet run's sensor unplug/replug events

    def __post_init__(self) -> None:
        if self.mission.refine_s > 0 and self.sensor.model != "poisson":
            raise ValueError(
                "mission.refine_s needs [sensor] model = 'poisson' (the estimate needs counts)"
            )


def load_scenario(path: str | Path) -> tuple[Scenario, Path]:
    """Read and validate a scenario; returns it with the directory relative paths start from."""
    path = Path(path)
    try:
        data = loads_bounded(read_text(path), str(path))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    except ConfigError as exc:
        raise ScenarioError(f"scenario {exc}") from None
    scenario = parse_scenario(data, where=str(path))
    controller_config(scenario, where=str(path))  # validate the [controller] keys now
    return scenario, path.parent


def parse_scenario(data: dict[str, Any], where: str = "scenario") -> Scenario:
    """Validate a decoded TOML table; errors name `where` and the key path."""
    try:
        scenario = msgspec.convert(data, Scenario)
    except msgspec.ValidationError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc
    except (RecursionError, MemoryError) as exc:
        raise ScenarioError(f"{where}: cannot decode ({type(exc).__name__})") from None
    check_cost(scenario, where)
    return scenario


MAX_STEPS = 5_000_000
"""Most simulation steps (duration_s / dt_s) of one run: 69 h at the default 50 ms."""
MAX_WINDOW_SLOTS = 1_000_000
"""Most time steps in the sensor's counting window (window_s / dt_s)."""
MAX_ESTIMATED_BYTES = 2 * 1024**3
"""Most memory a run may need by the estimate below (the machine is shared; CI has 24 GiB)."""
_BYTES_PER_MEMBER_STEP = 2 * 2 * 8
"""Each step stores every member's position (two float64), and the track reductions copy it."""
_BYTES_PER_TICK = 800
_BYTES_PER_SLOT_TICK = 200
"""A control decision and its slots, as Python objects (tracemalloc: ~1.4 kB a tick, 3 slots)."""
_BYTES_PER_WINDOW_SLOT = 3 * 8
"""The Poisson sensor's ring buffer: counts and a position per member per step."""


@dataclass(frozen=True)
class ScenarioCost:
    """What a `radswarm sim run` of a scenario allocates, known before allocating any of it."""

    steps: int
    control_ticks: int
    window_slots: int
    estimated_bytes: int


def scenario_cost(scenario: Scenario) -> ScenarioCost:
    """Steps, control ticks, sensor-window slots and a memory estimate (pure arithmetic)."""
    steps = round(scenario.duration_s / scenario.dt_s) + round(
        scenario.mission.refine_s / scenario.dt_s
    )
    every = max(1, round(1.0 / (scenario.swarm.control_rate_hz * scenario.dt_s)))
    ticks = steps // every
    n = scenario.swarm.n_uas
    slots = max(1, round(scenario.sensor.window_s / scenario.dt_s))
    if scenario.sensor.model != "poisson":
        slots = 1
    estimate = (
        (steps + 1) * n * _BYTES_PER_MEMBER_STEP
        + ticks * (_BYTES_PER_TICK + n * _BYTES_PER_SLOT_TICK)
        + slots * n * _BYTES_PER_WINDOW_SLOT
    )
    return ScenarioCost(steps, ticks, slots, estimate)


def check_cost(scenario: Scenario, where: str = "scenario") -> ScenarioCost:
    """Refuse a scenario whose run would not fit, with the numbers, before anything is made."""
    cost = scenario_cost(scenario)
    if cost.steps > MAX_STEPS:
        raise ScenarioError(
            f"{where}: (duration_s + mission.refine_s) / dt_s = ({scenario.duration_s:g} + "
            f"{scenario.mission.refine_s:g}) / {scenario.dt_s:g} = "
            f"{cost.steps:.3g} steps, more than {MAX_STEPS:.3g}"
        )
    if cost.window_slots > MAX_WINDOW_SLOTS:
        raise ScenarioError(
            f"{where}: [sensor] window_s / dt_s = {scenario.sensor.window_s:g} / "
            f"{scenario.dt_s:g} = {cost.window_slots:.3g} slots, more than {MAX_WINDOW_SLOTS:.3g}"
        )
    if cost.estimated_bytes > MAX_ESTIMATED_BYTES:
        raise ScenarioError(
            f"{where}: the run would need about {cost.estimated_bytes / 1024**3:.1f} GiB "
            f"({cost.steps} steps, {scenario.swarm.n_uas} UAS), more than "
            f"{MAX_ESTIMATED_BYTES / 1024**3:.0f} GiB"
        )
    return cost


def build_field(scenario: Scenario, base_dir: Path) -> Field:
    """The field of a scenario; a grid path is relative to the scenario file."""
    spec = scenario.field
    grid = None
    if spec.grid is not None:
        try:
            grid = GridField.load(base_dir / spec.grid)
        except FieldError as exc:
            raise ScenarioError(f"[field] grid: {exc}") from exc
    return Field(
        sources=tuple(
            PointSource(
                s.position_m,
                s.strength_cps_at_1m,
                s.velocity_mps,
                nuclide=s.nuclide,
                air_mu_per_m=None if s.nuclide == "Cs137" else nuclide_air_mu_per_m(s.nuclide),
            )
            for s in spec.sources
        ),
        obstacles=tuple(BoxObstacle(o.min_m, o.max_m, o.mu_per_m) for o in spec.obstacles),
        background_cps=spec.background_cps,
        air_mu_per_m=spec.air_mu_per_m,
        grid=grid,
    )


def nuclide_air_mu_per_m(nuclide: str) -> float:
    """Air attenuation at a nuclide's lines (the Cs-137 default stays the field's value)."""
    from shared.localization.air import mu_per_m_of_lines
    from shared.spectra.library import load_library

    lines = [(e, i) for e, i in load_library().lines_of(nuclide) if e >= 100.0]
    return mu_per_m_of_lines(lines or load_library().lines_of(nuclide))


def controller_config(scenario: Scenario, where: str = "scenario") -> ControllerConfig:
    """Map the scenario's swarm and mission sections (and [controller]) to the controller."""
    sw, mi = scenario.swarm, scenario.mission
    base: dict[str, Any] = {
        "mode": "hold" if mi.mode == "survey" else mi.mode,  # survey lanes bypass the controller
        "contour_cps": mi.contour_cps,
        "radius_m": sw.radius_m,
        "max_speed_mps": sw.max_speed_mps,
        "estimator": sw.estimator,
        "spin_min_radps": sw.spin_min_radps,
        "spin_max_radps": sw.spin_max_radps,
        "spin_direction": sw.spin_direction,
        "spin_rate_radps": mi.spin_rate_radps,
        "contour_direction": mi.contour_direction,
        "geofence_min_m": sw.geofence_min_m,
        "geofence_max_m": sw.geofence_max_m,
    }
    clash = sorted(set(base) & set(scenario.controller))
    if clash:
        raise ScenarioError(
            f"{where}: [controller] must not repeat keys set in [swarm]/[mission]: {clash}"
        )
    try:
        return msgspec.convert({**base, **scenario.controller}, ControllerConfig)
    except msgspec.ValidationError as exc:
        raise ScenarioError(f"{where}: [controller]/[swarm]/[mission]: {exc}") from exc


def mission_from_scenario(
    scenario: Scenario, datum: Datum, fleet: str, mission_id: str, altitude_m: float = 10.0
) -> Mission:
    """The mission a scenario describes, as the ground station will serve it.

    The geofence is the scenario's, or a 400 m square about the start (the field of a demo).
    """
    sw, mi = scenario.swarm, scenario.mission
    cx, cy = sw.start_center_m
    lo = sw.geofence_min_m or (cx - 200.0, cy - 200.0)
    hi = sw.geofence_max_m or (cx + 200.0, cy + 200.0)
    return Mission(
        t_ns=time.time_ns(),
        seq=0,
        fleet_id=fleet,
        mission_id=mission_id,
        mode=mi.mode,
        datum_lat_deg=datum.lat_deg,
        datum_lon_deg=datum.lon_deg,
        datum_alt_m=datum.alt_m,
        altitude_m=altitude_m,
        contour_cps=mi.contour_cps or 0.0,
        radius_m=sw.radius_m,
        max_speed_mps=sw.max_speed_mps,
        max_accel_mps2=sw.max_accel_mps2,
        spin_min_radps=sw.spin_min_radps,
        spin_max_radps=sw.spin_max_radps,
        geofence=Geofence(lo[0], lo[1], hi[0], hi[1]),
        start_east_m=cx,
        start_north_m=cy,
        area_min_m=mi.area_min_m or (0.0, 0.0),
        area_max_m=mi.area_max_m or (0.0, 0.0),
        line_spacing_m=mi.line_spacing_m or 0.0,
        battery_reserve_fraction=mi.battery_reserve_fraction,
    )
