"""The mission's spectra as N42-2012 files: one per UAS and sensor, summed over the mission.

Each file holds the sensor's summed counts (`spectrum_sum.SpectrumSum`), the summed live and
real times, the start of the first accumulation, the newest energy calibration and resolution
of the sensor, and the mean position of the sensor's fused measurements (non-stale ones) as
the RadInstrumentState GeographicPoint: where, on average, the spectrum was taken. InterSpec
and `shared.spectra.read_spectrum` read them.

Wire calibrations are E(ch) = Σ c_k ch^k with ch the channel *index* (the channel's centre,
as in the GR1 and eMorpho layers); N42 and `shared.spectra` use the channel-edge coordinate
x = ch + 0.5, so the polynomial is shifted by half a channel here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.polynomial import Polynomial

from services.ground_station.recording import Recording, SensorKey
from services.ground_station.spectrum_sum import SpectrumSum
from shared.spectra import EnergyCalibration, ResolutionModel, Spectrum, write_n42
from shared.spectra.io import GeoPosition, calibration_problem

log = logging.getLogger(__name__)

DETECTOR_KINDS = {"czt": "CZT", "clyc": "CLYC"}


@dataclass(frozen=True)
class N42Written:
    path: Path
    counts: int
    live_time_s: float
    accumulations: int


def edge_calibration(coeffs: list[float], n_channels: int) -> EnergyCalibration | None:
    """The wire's channel-index polynomial as an edge-coordinate calibration (None if unusable:
    the N42 is then written without one, so it still reads back, rather than with energies
    no reader accepts)."""
    if not coeffs:
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        shifted = Polynomial([float(c) for c in coeffs])(Polynomial([-0.5, 1.0]))
    try:
        cal = EnergyCalibration(tuple(float(c) for c in shifted.coef))
    except ValueError as error:
        log.warning("spectrum calibration not usable", extra={"fields": {"reason": str(error)}})
        return None
    problem = calibration_problem(cal, n_channels)
    if problem is not None:
        log.warning("spectrum calibration not usable", extra={"fields": {"reason": problem}})
        return None
    return cal


def resolution(fwhm_model_keV: list[float]) -> ResolutionModel | None:
    if not fwhm_model_keV:
        return None
    a, b, c = [*fwhm_model_keV, 0.0, 0.0, 0.0][:3]
    try:
        return ResolutionModel(float(a), float(b), float(c))
    except ValueError as error:
        log.warning("spectrum resolution not usable", extra={"fields": {"reason": str(error)}})
        return None


def mean_position(recording: Recording, key: SensorKey) -> GeoPosition | None:
    """Mean lat/lon/alt of the sensor's non-stale fused measurements (None without any)."""
    uas, sensor = key
    rows = [
        (m.lat_deg, m.lon_deg, m.alt_m)
        for m in recording.fused.get(uas, {}).values()
        if m.sensor_id == sensor and not m.stale
    ]
    if not rows:
        return None
    lat, lon, alt = np.mean(np.array(rows), axis=0)
    return GeoPosition(float(lat), float(lon), float(alt))


def summed_spectrum(key: SensorKey, total: SpectrumSum, mission_id: str) -> Spectrum:
    """The library `Spectrum` of a sensor's mission sum."""
    latest = total.latest
    if latest is None:
        raise ValueError(f"no spectrum recorded for {key[0]}/{key[1]}")
    kind = key[1].split("-", 1)[0]
    counts = total.counts().astype(float)
    return Spectrum(
        counts,
        total.live_time_s,
        max(total.real_time_s, total.live_time_s),
        total.first_start_ns,
        edge_calibration(latest.energy_cal_keV, counts.size),
        resolution(latest.fwhm_model_keV),
        DETECTOR_KINDS.get(kind, kind or None),
        f"{key[0]} {key[1]} mission {mission_id}: sum of {total.accumulations} accumulations",
        {"model": key[1]},
    )


def write_spectra(recording: Recording, out_dir: Path, mission_id: str) -> list[N42Written]:
    """`out_dir/{uas}_{sensor}.n42` for every sensor with a spectrum; returns what was written."""
    written = []
    for key in sorted(recording.spectrum_sums):
        total = recording.spectrum_sums[key]
        if total.latest is None:
            continue
        if total.rejected:
            log.warning(
                "spectra not summed",
                extra={"fields": {"uas": key[0], "sensor": key[1], **total.rejected}},
            )
        try:
            spectrum = summed_spectrum(key, total, mission_id)
        except ValueError as error:
            log.warning(
                "spectrum skipped",
                extra={"fields": {"uas": key[0], "sensor": key[1], "reason": str(error)}},
            )
            continue
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / f"{key[0]}_{key[1]}.n42"
        write_n42(path, spectrum, mean_position(recording, key))
        written.append(
            N42Written(path, int(spectrum.counts.sum()), spectrum.live_time_s, total.accumulations)
        )
    return written
