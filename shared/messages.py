"""The radswarm wire schema: one msgspec Struct per stream of the key table (docs/architecture.md).

Why msgspec Structs: decoding *is* validation. Every range and length below is declared with
`msgspec.Meta`, so a receiver that decodes a payload into its type has checked it, and a bad
payload fails with an error that names the field (`Expected int >= 0 - at $.seq`). Every float
is bounded, which also rejects NaN and infinities.

Every message is tagged with its schema name (the `schema` field on the wire, from the class
tag) and carries `version` (the schema's major version: a receiver rejects majors it does not
know), `t_ns` (acquisition time, integer ns in the fleet timebase: GPS-disciplined UTC) and
`seq` (per publisher, monotonic, so gaps prove loss). Fields are added with defaults, never
renamed: unknown fields from newer publishers are ignored, so old receivers keep working.
"""

from __future__ import annotations

from collections.abc import Callable
from operator import attrgetter
from typing import Annotated, Any, Literal, get_args, get_origin, get_type_hints

import msgspec
from msgspec import Meta

from shared.ids import ID_MAX_LENGTH, ID_PATTERN, validate_id

SIGNATURE_MAX_BYTES = 128
"""A raw ECDSA P-256 signature is 64 bytes; the bound leaves room for a larger curve."""

# --- constrained scalar types: units are in the field names, ranges are physical ----------

Id = Annotated[
    str,
    Meta(min_length=1, max_length=ID_MAX_LENGTH, extra_json_schema={"pattern": ID_PATTERN}),
]
"""A fleet, UAS, sensor or brain id. Its characters are checked by `_check_ids` (from each
struct's `__post_init__`, which msgspec runs on decode too) against a cache of ids already seen,
not by a `Meta(pattern)`: a stream carries the same few ids in every message, and two regex
calls per message were 60 % of decoding a CountBatch. The JSON Schema still states the rule."""
TimeNs = Annotated[int, Meta(ge=0, le=2**63 - 1, description="integer ns, fleet timebase")]
Seq = Annotated[int, Meta(ge=0, le=2**63 - 1)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1e18)]
Fraction = Annotated[float, Meta(ge=0.0, le=1.0)]
LatDeg = Annotated[float, Meta(ge=-90.0, le=90.0)]
LonDeg = Annotated[float, Meta(ge=-180.0, le=180.0)]
AltM = Annotated[float, Meta(ge=-1000.0, le=100_000.0)]
LocalM = Annotated[float, Meta(ge=-1e7, le=1e7, description="metres in local ENU")]
SpeedMps = Annotated[float, Meta(ge=-1000.0, le=1000.0)]
AngleRad = Annotated[float, Meta(ge=-100.0, le=100.0)]
Finite = Annotated[float, Meta(ge=-1e18, le=1e18)]
EnergyKeV = Annotated[float, Meta(ge=0.0, le=100_000.0)]
Name = Annotated[str, Meta(min_length=1, max_length=64)]
Text = Annotated[str, Meta(max_length=1024)]
Signer = Annotated[str, Meta(max_length=ID_MAX_LENGTH + 8)]
"""The certificate common name (`{role}-{id}`) of a signed message's issuer; empty: unsigned."""
Signature = Annotated[bytes, Meta(max_length=SIGNATURE_MAX_BYTES)]
"""ECDSA P-256 over the message without `sig` (`shared.signing`); empty: unsigned."""
Channels = Annotated[list[Annotated[int, Meta(ge=0, le=2**32 - 1)]], Meta(max_length=65536)]
Coefficients = Annotated[list[Finite], Meta(max_length=8)]
DoseRate = Annotated[float, Meta(ge=-1.0, le=1e12, description="µSv/h; -1 = not measured")]

SchemaVersion = Literal[1]
SensorKind = Literal["czt", "clyc"]
FixQuality = Literal["none", "2d", "3d", "dgps", "rtk_float", "rtk_fixed"]
MissionMode = Literal["seek", "contour", "hold", "abort", "survey", "refine"]
AbortAction = Literal["land", "rtl"]
HealthStatus = Literal["starting", "ok", "degraded", "failed"]


class Message(msgspec.Struct, kw_only=True, tag_field="schema", frozen=True, gc=False):
    """Common header of every message on the mesh.

    `version` is the schema's major version; it is a literal, so a receiver rejects a major it
    does not speak while decoding (C speed, no Python hook on the hot path). Messages are
    trees without reference cycles, so they are not tracked by the cycle collector (`gc=False`):
    at 100 k messages/s the collector's scans otherwise cost as much as decoding.
    """

    version: SchemaVersion = 1
    t_ns: TimeNs
    seq: Seq

    def __post_init__(self) -> None:
        # Inlined hot path of `_check_ids` (a Python call fewer per decoded message).
        getter = _SCALAR_ID_GETTERS.get(type(self))
        if getter is None or not _VALID_IDS.issuperset(getter(self)):
            _check_ids(self)


_ID_FIELDS: dict[type, tuple[str, ...]] = {}
"""Per struct type, the names of its `Id` (or list-of-`Id`) fields; filled at the module's end."""
_SCALAR_ID_GETTERS: dict[type, Callable[[Any], tuple[str, ...]]] = {}
"""For types whose ids are all plain strings: a C getter of the ids as a tuple (the hot path)."""
_VALID_IDS: set[str] = set()
_VALID_IDS_MAX = 4096
"""Bounded, so that a peer sending ever new ids cannot grow it without limit."""


def _check_ids(struct: msgspec.Struct) -> None:
    """Raise `InvalidIdError` (msgspec reports it as a ValidationError) for a bad id field,
    and remember the good ones: `Message.__post_init__` skips this call when a C getter of the
    ids and one `issuperset` show that they were all seen before (the hot path)."""
    for name in _ID_FIELDS.get(type(struct), ()):
        value = getattr(struct, name)
        for item in (value,) if isinstance(value, str) else value:
            if item not in _VALID_IDS:
                validate_id(item, name)
                if len(_VALID_IDS) >= _VALID_IDS_MAX:
                    _VALID_IDS.clear()
                _VALID_IDS.add(item)


# --- sensors ---------------------------------------------------------------------------------


class SensorInfo(Message, tag="sensor_info", kw_only=True):
    """What a plugged sensor is: answered by the `sensor/{s}/info` queryable."""

    uas_id: Id
    sensor_id: Id
    kind: SensorKind
    model: Name
    serial: Name
    firmware: Annotated[str, Meta(max_length=64)] = ""
    n_channels: Annotated[int, Meta(ge=1, le=65536)]
    energy_cal_keV: Coefficients = msgspec.field(default_factory=list)
    """Polynomial E(ch) = Σ c_k ch^k in keV; empty when uncalibrated."""
    fwhm_model_keV: Coefficients = msgspec.field(default_factory=list)
    """Resolution FWHM(E) = √(a + bE + cE²) keV as [a, b, c]; empty when unknown."""
    gain: Finite = 0.0
    bias_v: Finite = 0.0
    lld_channel: Annotated[int, Meta(ge=0, le=65536)] = 0
    device_path: Text = ""
    plugged_t_ns: TimeNs = 0


class RoiCounts(msgspec.Struct, frozen=True, gc=False, forbid_unknown_fields=False):
    """Counts in one region of interest of the energy spectrum during a batch window."""

    name: Name
    lo_keV: EnergyKeV
    hi_keV: EnergyKeV
    counts: Annotated[int, Meta(ge=0)]
    rate_cps: NonNegative
    net_counts: Finite = 0.0
    """Photopeak counts: `counts` minus the continuum under the peak, estimated linearly from
    two side windows (docs/czt.md); may be negative. 0 with `net_var` 0: not measured."""
    net_var: NonNegative = 0.0
    """Variance of `net_counts` (the Poisson counts of the ROI and side windows, propagated)."""
    net_rate_cps: Finite = 0.0
    """`net_counts` per live second."""


class CountBatch(Message, tag="count_batch", kw_only=True):
    """Counts of one sensor over one window [t_ns, t_ns + duration_ns): what the swarm follows.

    Rates are live-time corrected (counts / live_time_s); counts are kept as well, because the
    controller weighs readings by their Poisson variance.
    """

    uas_id: Id
    sensor_id: Id
    duration_ns: Annotated[int, Meta(ge=1, le=3_600_000_000_000)]
    live_time_s: NonNegative
    gross_counts: Annotated[int, Meta(ge=0)]
    gross_rate_cps: NonNegative
    rois: Annotated[list[RoiCounts], Meta(max_length=64)] = msgspec.field(default_factory=list)
    gamma_counts: Annotated[int, Meta(ge=0)] = 0
    gamma_rate_cps: NonNegative = 0.0
    neutron_counts: Annotated[int, Meta(ge=0)] = 0
    neutron_rate_cps: NonNegative = 0.0
    dropped_events: Annotated[int, Meta(ge=0)] = 0
    dose_rate_usv_h: DoseRate = -1.0
    """Ambient dose equivalent rate H*(10) from this window's spectrum (the sensor's G(E)
    spectrum-to-dose function), µSv/h; -1 when the sensor has none."""
    dose_rate_unc_usv_h: NonNegative = 0.0
    """1σ counting uncertainty of `dose_rate_usv_h` (Poisson), µSv/h."""


class Spectrum(Message, tag="spectrum", kw_only=True):
    """An accumulated energy spectrum; `t_ns` is the start of the accumulation."""

    uas_id: Id
    sensor_id: Id
    real_time_s: NonNegative
    live_time_s: NonNegative
    counts: Channels
    energy_cal_keV: Coefficients = msgspec.field(default_factory=list)
    fwhm_model_keV: Coefficients = msgspec.field(default_factory=list)


class Peak(msgspec.Struct, frozen=True, gc=False):
    """A fitted photopeak."""

    energy_keV: EnergyKeV
    fwhm_keV: NonNegative
    net_area: Finite
    net_area_unc: NonNegative
    significance: Finite
    channel: NonNegative = 0.0


class NuclideId(msgspec.Struct, frozen=True, gc=False):
    """A nuclide the identification believes is present, with its evidence."""

    name: Name
    confidence: Fraction
    lines_keV: Annotated[list[EnergyKeV], Meta(max_length=64)] = msgspec.field(default_factory=list)
    category: Annotated[str, Meta(max_length=32)] = ""


class PeakReport(Message, tag="peak_report", kw_only=True):
    """Peaks and nuclides from a sliding window spectrum; `t_ns` is the window start."""

    uas_id: Id
    sensor_id: Id
    live_time_s: NonNegative
    real_time_s: NonNegative
    peaks: Annotated[list[Peak], Meta(max_length=256)] = msgspec.field(default_factory=list)
    nuclides: Annotated[list[NuclideId], Meta(max_length=64)] = msgspec.field(default_factory=list)


class PsdSummary(Message, tag="psd_summary", kw_only=True):
    """Neutron/gamma pulse-shape discrimination state of a CLYC sensor."""

    uas_id: Id
    sensor_id: Id
    events: Annotated[int, Meta(ge=0)]
    gammas: Annotated[int, Meta(ge=0)]
    neutrons: Annotated[int, Meta(ge=0)]
    fom: NonNegative
    fom_unc: NonNegative
    psd_boundary: Finite
    neutron_fraction: Fraction
    neutron_peak_keVee: NonNegative = 0.0


# --- navigation and fusion -------------------------------------------------------------------


class NavFix(Message, tag="nav_fix", kw_only=True):
    """A position fix: WGS-84 and local ENU about the fleet datum; `t_ns` is the fix epoch."""

    uas_id: Id
    lat_deg: LatDeg
    lon_deg: LonDeg
    alt_m: AltM
    """Height above the WGS-84 ellipsoid."""
    east_m: LocalM
    north_m: LocalM
    up_m: LocalM
    fix: FixQuality
    h_acc_m: NonNegative
    v_acc_m: NonNegative
    vel_east_mps: SpeedMps = 0.0
    vel_north_mps: SpeedMps = 0.0
    vel_up_mps: SpeedMps = 0.0
    yaw_rad: AngleRad = 0.0
    battery_fraction: Annotated[float, Meta(ge=-1.0, le=1.0)] = -1.0
    """Remaining battery 0..1, or -1 when the autopilot does not say."""
    battery_v: NonNegative = 0.0
    mode: Annotated[str, Meta(max_length=32)] = ""
    armed: bool = False
    source: Annotated[str, Meta(max_length=16)] = ""
    clock_offset_ns: Annotated[int, Meta(ge=-(2**62), le=2**62)] = 0
    """Autopilot/GPS time minus companion clock, as estimated by TIMESYNC/SYSTEM_TIME."""
    satellites: Annotated[int, Meta(ge=0, le=255)] = 0
    clock_offset_unc_ns: Annotated[int, Meta(ge=0, le=2**62)] = 0
    """1-sigma bound of `clock_offset_ns` (half the best TIMESYNC round trip); 0 = unknown."""


class FusedMeasurement(Message, tag="fused", kw_only=True):
    """A count batch geotagged at its mid-time: the unit the swarm and the map are built from.

    `t_ns` is the window mid-time. `seq` numbers the fused stream of one UAS (the history
    queryable serves seq ranges), `batch_seq` is the source batch's seq on its sensor stream.
    """

    uas_id: Id
    sensor_id: Id
    batch_seq: Seq
    duration_ns: Annotated[int, Meta(ge=1, le=3_600_000_000_000)]
    live_time_s: NonNegative
    gross_counts: Annotated[int, Meta(ge=0)]
    gross_rate_cps: NonNegative
    rois: Annotated[list[RoiCounts], Meta(max_length=64)] = msgspec.field(default_factory=list)
    neutron_counts: Annotated[int, Meta(ge=0)] = 0
    neutron_rate_cps: NonNegative = 0.0
    lat_deg: LatDeg
    lon_deg: LonDeg
    alt_m: AltM
    east_m: LocalM
    north_m: LocalM
    up_m: LocalM
    pos_unc_m: NonNegative
    fix: FixQuality
    stale: bool = False
    """No bracketing fixes within the allowed gap: position held, not to be used for control."""
    flags: Annotated[list[Name], Meta(max_length=16)] = msgspec.field(default_factory=list)
    dose_rate_usv_h: DoseRate = -1.0
    """H*(10) rate of the source batch, µSv/h; -1 when its sensor has no dose function."""
    dose_rate_unc_usv_h: NonNegative = 0.0


# --- health ----------------------------------------------------------------------------------


class Health(Message, tag="health", kw_only=True):
    """Periodic health of one service: what it does, what it drops, whether it keeps up."""

    service: Name
    uas_id: Annotated[str, Meta(max_length=ID_MAX_LENGTH)] = ""
    """Empty for ground services."""
    status: HealthStatus
    detail: Text = ""
    uptime_s: NonNegative
    loop_lag_ms: NonNegative
    rates_hz: dict[Name, NonNegative] = msgspec.field(default_factory=dict)
    counters: dict[Name, Annotated[int, Meta(ge=0)]] = msgspec.field(default_factory=dict)
    """Monotonic counters: messages out/in, drops, decode errors, device errors…"""


# --- preflight -------------------------------------------------------------------------------

PreflightVerdict = Literal["go", "warn", "no-go"]


class PreflightCheck(msgspec.Struct, frozen=True, gc=False, forbid_unknown_fields=False):
    """One preflight check of a drone: its verdict and, when not plainly go, why."""

    name: Name
    verdict: PreflightVerdict
    reason: Text = ""


class Preflight(Message, tag="preflight", kw_only=True):
    """A drone's go / no-go: answered by its agent on the `uas/{u}/preflight` queryable.

    `verdict` is the worst of the checks' (no-go > warn > go); a drone with no checks is no-go.
    """

    uas_id: Id
    verdict: PreflightVerdict = "no-go"
    checks: Annotated[list[PreflightCheck], Meta(max_length=64)] = msgspec.field(
        default_factory=list
    )


# --- swarm -----------------------------------------------------------------------------------


class Slot(msgspec.Struct, frozen=True, gc=False):
    """One member's place in the formation at the command's time."""

    uas_id: Id
    index: Annotated[int, Meta(ge=0, le=255)]
    east_m: LocalM
    north_m: LocalM

    __post_init__ = Message.__post_init__


class SwarmCommand(Message, tag="swarm_cmd", kw_only=True):
    """The formation command the brain publishes at 10 Hz; agents derive their setpoints.

    An agent follows its slot, advancing it by the spin rate and the centre velocity for the
    time since `t_ns` (feed-forward between commands); `valid_for_s` bounds that extrapolation.
    `seq` never exceeds `t_ns` in ms (a brain starts it at its clock in ms, at most 100 Hz):
    agents refuse a command whose `seq` does, rather than adopting it as the newest.
    """

    brain_id: Id
    mission_id: Annotated[str, Meta(max_length=64)] = ""
    mode: MissionMode
    center_east_m: LocalM
    center_north_m: LocalM
    altitude_m: Annotated[float, Meta(ge=0.0, le=1000.0)]
    """Height above the datum (local up)."""
    vel_east_mps: SpeedMps
    vel_north_mps: SpeedMps
    heading_rad: AngleRad
    radius_m: Annotated[float, Meta(ge=0.0, le=1000.0)]
    spin_phase_rad: AngleRad
    spin_rate_radps: Annotated[float, Meta(ge=-10.0, le=10.0)]
    slots: Annotated[list[Slot], Meta(max_length=64)]
    valid_for_s: Annotated[float, Meta(gt=0.0, le=10.0)] = 1.0
    signer: Signer = ""
    """Who signed it (`brain-{brain_id}`); agents of a secure fleet accept only signed commands."""
    sig: Signature = b""


class SourceEstimate(msgspec.Struct, frozen=True, gc=False):
    """Where the brain believes a source is (local ENU), with a 1-sigma radius."""

    east_m: LocalM
    north_m: LocalM
    unc_m: NonNegative


class SwarmState(Message, tag="swarm_state", kw_only=True):
    """The brain's estimate and control state, for operators and the recorder."""

    brain_id: Id
    mode: MissionMode
    members: Annotated[list[Id], Meta(max_length=64)]
    t_avg_cps: NonNegative
    grad_east_cps_per_m: Finite
    grad_north_cps_per_m: Finite
    theta_h_rad: AngleRad
    heading_rad: AngleRad
    error_cps: Finite
    """e_s = T_r − T_m."""
    r_c: Finite
    spin_rate_radps: Annotated[float, Meta(ge=-10.0, le=10.0)]
    estimator: Annotated[str, Meta(max_length=32)] = "circle"
    curvature_per_m: Finite = 0.0
    source: SourceEstimate | None = None
    on_contour: bool = False
    survey_lanes_done: Annotated[int, Meta(ge=0, le=10_000)] = 0
    survey_lanes_total: Annotated[int, Meta(ge=0, le=10_000)] = 0
    """Survey progress: lanes flown of the plan's (0 of 0 before the plan is made)."""


# --- ground: source estimates -----------------------------------------------------------------

EstimateStatus = Literal["ok", "not_enough_data", "failed"]


class Ellipse95(msgspec.Struct, frozen=True, gc=False):
    """The 95 % region of a source's position: semi-axes in metres, major axis from east,
    counter-clockwise. `None` semi-axes: the region is unbounded (not constrained)."""

    major_m: NonNegative | None
    minor_m: NonNegative | None
    angle_deg: Annotated[float, Meta(ge=-180.0, le=180.0)]


class EstimatedSource(msgspec.Struct, frozen=True, gc=False, kw_only=True):
    """One point source found in one channel (local ENU about the fleet datum).

    `strength_cps_at_1m` is the CZT gross-equivalent rate at 1 m (the scenario's unit) when the
    channel's detector response is known, else the channel's own (`channel_strength_cps_at_1m`);
    `reported` marks the sources the mission products list (docs/localization.md, ground).
    """

    channel: Name
    nuclide: Annotated[str, Meta(max_length=64)] | None = None
    east_m: LocalM
    north_m: LocalM
    strength_cps_at_1m: NonNegative
    strength_unc: NonNegative | None = None
    """1 sigma, in the unit of `strength_cps_at_1m`; None when not constrained."""
    channel_strength_cps_at_1m: NonNegative
    ellipse_95: Ellipse95
    significance: NonNegative | None = None
    open: bool = False
    flags: Annotated[list[Name], Meta(max_length=8)] = msgspec.field(default_factory=list)
    activity_MBq: NonNegative | None = None
    dose_uSv_h_at_1m: NonNegative | None = None
    reported: bool = False


class ChannelEstimate(msgspec.Struct, frozen=True, gc=False, kw_only=True):
    """How one channel's estimate went: its status, why, and what it used."""

    channel: Name
    status: EstimateStatus
    message: Text = ""
    n_used: Annotated[int, Meta(ge=0)] = 0
    n_excluded: Annotated[int, Meta(ge=0)] = 0
    background_cps: NonNegative | None = None


class SourceEstimates(Message, tag="source_estimates", kw_only=True):
    """The ground station's live source estimate from the fused measurements, per channel.

    `t_ns` is the newest measurement used; sources are sorted strongest first.
    """

    mission_id: Annotated[str, Meta(max_length=64)] = ""
    n_measurements: Annotated[int, Meta(ge=0)]
    """Fused measurements considered (before binning and exclusions)."""
    compute_ms: NonNegative
    sources: Annotated[list[EstimatedSource], Meta(max_length=64)] = msgspec.field(
        default_factory=list
    )
    channels: Annotated[list[ChannelEstimate], Meta(max_length=64)] = msgspec.field(
        default_factory=list
    )


# --- mission ---------------------------------------------------------------------------------


class Geofence(msgspec.Struct, frozen=True, gc=False, forbid_unknown_fields=True):
    """An axis-aligned box in local ENU metres; commands and setpoints never leave it."""

    min_east_m: LocalM
    min_north_m: LocalM
    max_east_m: LocalM
    max_north_m: LocalM
    max_up_m: Annotated[float, Meta(gt=0.0, le=1000.0)] = 120.0

    def __post_init__(self) -> None:
        if self.min_east_m >= self.max_east_m or self.min_north_m >= self.max_north_m:
            raise ValueError("geofence min must be below max on both axes")


class Recall(msgspec.Struct, frozen=True, gc=False, forbid_unknown_fields=False):
    """One drone sent back by the operator while the rest of the swarm flies on."""

    uas_id: Id
    action: AbortAction

    __post_init__ = Message.__post_init__


class Mission(Message, tag="mission", kw_only=True):
    """Mission parameters: what the fleet does, put by the ground and served by a queryable."""

    fleet_id: Id
    mission_id: Id
    mode: MissionMode
    datum_lat_deg: LatDeg
    datum_lon_deg: LonDeg
    datum_alt_m: AltM
    altitude_m: Annotated[float, Meta(gt=0.0, le=1000.0)]
    contour_cps: NonNegative = 0.0
    roi: Annotated[str, Meta(max_length=64)] = "gross"
    """Which rate the swarm follows: 'gross' or the name of an ROI (e.g. 'cs137_662')."""
    radius_m: Annotated[float, Meta(gt=0.0, le=1000.0)] = 2.0
    max_speed_mps: Annotated[float, Meta(gt=0.0, le=30.0)] = 2.0
    max_accel_mps2: Annotated[float, Meta(gt=0.0, le=20.0)] = 2.0
    spin_min_radps: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.05
    spin_max_radps: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.3
    geofence: Geofence
    start_east_m: LocalM = 0.0
    start_north_m: LocalM = 0.0
    on_abort: AbortAction = "land"
    area_min_m: tuple[LocalM, LocalM] = (0.0, 0.0)
    """Survey: the area's south-west corner (east, north)."""
    area_max_m: tuple[LocalM, LocalM] = (0.0, 0.0)
    """Survey: the area's north-east corner (east, north)."""
    line_spacing_m: Annotated[float, Meta(ge=0.0, le=1e4)] = 0.0
    """Survey: the distance between lawnmower lanes (east–west lanes, docs/swarm.md)."""
    recalled: Annotated[list[Recall], Meta(max_length=64)] = msgspec.field(default_factory=list)
    """Drones the operator sent back (`rtl`) or down (`land`): their agents leave the formation
    and the brain gives them no slot; the others go on with the mission."""
    issued_by: Annotated[str, Meta(max_length=64)] = ""
    """The operator whose action produced this revision ("" for a mission file at start)."""
    battery_reserve_fraction: Fraction = 0.2
    """A drone whose battery (as its autopilot reports it) falls below this fraction returns to
    launch on its own and leaves the formation; the others fly on. Preflight is no-go below it."""
    refine_east_m: LocalM = 0.0
    refine_north_m: LocalM = 0.0
    """Refine: the source estimate the swarm orbits (local ENU). It travels in the signed
    mission, not in a message of its own, so that only the ground can steer the swarm."""
    refine_radius_m: Annotated[float, Meta(ge=0.0, le=1000.0)] = 0.0
    """Refine: the orbit's radius (> 0 in mode `refine`; the whole orbit inside the geofence)."""
    refine_channel: Annotated[str, Meta(max_length=64)] = ""
    """Refine: the estimate's channel the target came from ('gross', an ROI), for the record."""
    signer: Signer = ""
    """Who signed it (a `ground-{id}` identity); a secure fleet accepts only signed missions."""
    sig: Signature = b""

    def recall_of(self, uas_id: str) -> AbortAction | None:
        """The action this drone was recalled with, or None while it flies with the swarm."""
        for recall in self.recalled:
            if recall.uas_id == uas_id:
                return recall.action
        return None

    def __post_init__(self) -> None:
        Message.__post_init__(self)  # the fleet and mission ids, as for every message
        if len({r.uas_id for r in self.recalled}) != len(self.recalled):
            raise ValueError("a drone is recalled at most once")
        if self.mode == "contour" and self.contour_cps <= 0.0:
            raise ValueError("a contour mission needs contour_cps > 0")
        if self.spin_min_radps > self.spin_max_radps:
            raise ValueError("spin_min_radps must not exceed spin_max_radps")
        if self.mode == "survey":
            (e0, n0), (e1, n1) = self.area_min_m, self.area_max_m
            if not (e0 < e1 and n0 < n1):
                raise ValueError("a survey needs area_min_m below area_max_m")
            if self.line_spacing_m < 0.1 or (n1 - n0) / self.line_spacing_m > 10_000:
                raise ValueError("a survey needs line_spacing_m >= 0.1 and at most 10000 lanes")
        if self.mode == "refine":
            self._check_refine()
        if self.altitude_m > self.geofence.max_up_m:
            # the agent clamps every setpoint into the fence: such a mission could never
            # reach its altitude, so it is refused where it is written, not discovered in flight
            raise ValueError(
                f"altitude_m {self.altitude_m} exceeds the geofence's max_up_m "
                f"{self.geofence.max_up_m}"
            )

    def _check_refine(self) -> None:
        """An orbit the agents could fly whole: a radius, and every point inside the fence
        (they clamp setpoints to it, so a cut orbit would fly a different path)."""
        r, fence = self.refine_radius_m, self.geofence
        e, n = self.refine_east_m, self.refine_north_m
        if r <= 0.0:
            raise ValueError("a refine mission needs refine_radius_m > 0")
        if not (
            fence.min_east_m <= e - r
            and e + r <= fence.max_east_m
            and fence.min_north_m <= n - r
            and n + r <= fence.max_north_m
        ):
            raise ValueError(
                f"refine_east_m, refine_north_m, refine_radius_m: the orbit of {r} m about "
                f"({e}, {n}) leaves the geofence"
            )


ALL_MESSAGES: tuple[type[Message], ...] = (
    SensorInfo,
    CountBatch,
    Spectrum,
    PeakReport,
    PsdSummary,
    NavFix,
    FusedMeasurement,
    Health,
    Preflight,
    SwarmCommand,
    SwarmState,
    SourceEstimates,
    Mission,
)
"""Every message type, in key-table order; `radswarm schema` and the tap decoder use it."""

AnyMessage = (
    SensorInfo
    | CountBatch
    | Spectrum
    | PeakReport
    | PsdSummary
    | NavFix
    | FusedMeasurement
    | Health
    | Preflight
    | SwarmCommand
    | SwarmState
    | SourceEstimates
    | Mission
)


def _hint(struct_type: type[msgspec.Struct], name: str) -> Any:
    """A field's type, without the `Annotated` of a container (`list[Id]` under its length)."""
    hint = get_type_hints(struct_type, include_extras=True)[name]
    return get_args(hint)[0] if get_origin(hint) is Annotated and hint != Id else hint


def _id_field_names(struct_type: type[msgspec.Struct]) -> tuple[str, ...]:
    return tuple(
        field.name
        for field in msgspec.structs.fields(struct_type)
        if (hint := _hint(struct_type, field.name)) == Id
        or (get_origin(hint) is list and get_args(hint)[0] == Id)
    )


for _struct_type in (*ALL_MESSAGES, Slot, Recall):
    _ID_FIELDS[_struct_type] = _names = _id_field_names(_struct_type)
    if _names and all(get_origin(_hint(_struct_type, n)) is not list for n in _names):
        # attrgetter of one name returns the value itself, of two or more a tuple: ask for the
        # single name twice so that every getter returns a tuple.
        _SCALAR_ID_GETTERS[_struct_type] = attrgetter(*(_names if len(_names) > 1 else _names * 2))


def schema_name(message_type: type[Message]) -> str:
    """The tag a message type carries on the wire in its `schema` field."""
    return str(message_type.__struct_config__.tag)


def json_schemas() -> dict[str, Any]:
    """JSON Schema (2020-12) of every message, for users and for tools in other languages."""
    _, components = msgspec.json.schema_components(ALL_MESSAGES)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "radswarm wire schema",
        "description": (
            "Payloads are MessagePack maps with these fields; 'schema' names the type. "
            "Times are integer ns (GPS-disciplined UTC); positions in local ENU metres "
            "about the fleet datum or WGS-84 degrees."
        ),
        "oneOf": [{"$ref": f"#/$defs/{t.__name__}"} for t in ALL_MESSAGES],
        "$defs": components,
    }
