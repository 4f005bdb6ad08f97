"""Source estimates of a fast-sim run: the shared estimator on the run's per-step counts.

Why here and not in the estimator: which channels exist, what air attenuation each has, which
starts the mission offers (the contour's centre, the seek estimate) and how a channel's
strength maps back to the scenario's gross `strength_cps_at_1m` are facts of the simulator.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from services.sim.channels import (
    GROSS,
    SimChannel,
    counts_per_photon,
    main_lines,
    photopeak_fraction,
    sim_channels,
)
from services.sim.result import SimResult
from shared.localization import (
    Channel,
    Estimate,
    EstimatorConfig,
    Measurements,
    SourceEstimate,
    estimate_sources,
)
from shared.localization.activity import activity_mbq, dose_rate_usv_h_per_mbq_at_1m
from shared.localization.entries import source_entry
from shared.localization.obstacles import Box
from shared.mission_outputs import compute_metrics
from shared.radiation_field import Field
from shared.scenario import Scenario, nuclide_air_mu_per_m
from shared.spectra.library import load_library

K_MAX = 6


def mission_starts(result: SimResult) -> list[tuple[float, float]]:
    """Starts the mission offers: the seek estimate, and the centre of the late track."""
    out: list[tuple[float, float]] = []
    last = result.decisions[-1] if result.decisions else None
    if last is not None and last.source_east_m is not None and last.source_north_m is not None:
        out.append((last.source_east_m, last.source_north_m))
    centers = result.centers_m
    tail = centers[len(centers) // 2 :]
    tail = tail[np.all(np.isfinite(tail), axis=1)]
    if tail.size:
        out.append((float(tail[:, 0].mean()), float(tail[:, 1].mean())))
    return out


def channel_model(scenario: Scenario, field: Field, channel: SimChannel) -> Channel:
    """The estimator's view of a channel: air attenuation at its nuclide's lines, and the
    scenario's buildings (known to the operator, as a map would give them)."""
    nuclide = channel.nuclide
    if nuclide is None:
        nuclides = {s.nuclide for s in field.sources}
        nuclide = nuclides.pop() if len(nuclides) == 1 else "Cs137"
    mu = scenario.field.air_mu_per_m if nuclide == "Cs137" else nuclide_air_mu_per_m(nuclide)
    boxes = tuple(Box(o.min_m, o.max_m, o.mu_per_m) for o in field.obstacles)
    return Channel(air_mu_per_m=mu, min_distance_m=field.min_distance_m, obstacles=boxes)


def sim_metrics(scenario: Scenario, field: Field, result: SimResult) -> dict[str, Any]:
    """metrics.json of a fast-sim run: the mission's scores plus its source estimates."""
    return compute_metrics(
        scenario,
        field,
        result,
        result.decisions,
        result.wall_s,
        estimates=estimate_run(scenario, field, result),
        survey=result.survey,
        refine=result.refine,
    )


def estimate_run(scenario: Scenario, field: Field, result: SimResult) -> dict[str, Any]:
    """`sources_estimated` (the issue's contract) plus per-channel status, for metrics.json."""
    log = result.log
    if log is None:
        return {
            "sources_estimated": [],
            "sources_estimate_status": {GROSS: "not_enough_data"},
            "sources_estimate_message": {GROSS: "the radius_jitter sensor model has no counts"},
        }
    pos = log.positions_m.reshape(-1, 2)
    usable = log.alive.ravel()
    starts = mission_starts(result)
    channels = sim_channels(field)
    reported = [c for c in channels if c.nuclide is not None] or channels
    entries: list[dict[str, Any]] = []
    status: dict[str, str] = {}
    message: dict[str, str] = {}
    for ch in reported:
        meas = Measurements.from_arrays(
            pos[:, 0],
            pos[:, 1],
            np.full(pos.shape[0], log.dt_s),
            log.counts[ch.name].ravel(),
            usable=usable,
        )
        est = estimate_sources(
            meas, channel_model(scenario, field, ch), EstimatorConfig(k_max=K_MAX), starts
        )
        status[ch.name] = est.status
        message[ch.name] = est.message
        entries.extend(_entries(ch, est))
    entries.sort(key=lambda e: -(e["strength_cps_at_1m"] or 0.0))
    return {
        "sources_estimated": entries,
        "sources_estimate_status": status,
        "sources_estimate_message": message,
    }


def _entries(ch: SimChannel, est: Estimate) -> list[dict[str, Any]]:
    scale = 1.0 if ch.nuclide is None else 1.0 / photopeak_fraction(ch.nuclide)
    return [_entry(ch, s, scale) for s in est.sources]


def _entry(ch: SimChannel, s: SourceEstimate, to_gross: float) -> dict[str, Any]:
    activity = dose = None
    if ch.nuclide is not None:
        activity = activity_mbq(
            s.strength_cps_at_1m, main_lines(ch.nuclide), lambda e: counts_per_photon(e, True)
        )
        dose = activity * dose_rate_usv_h_per_mbq_at_1m(load_library().lines_of(ch.nuclide))
    return source_entry(
        s,
        channel=ch.name,
        nuclide=ch.nuclide,
        to_gross=to_gross,
        activity_MBq=activity,
        dose_uSv_h_at_1m=dose,
    )
