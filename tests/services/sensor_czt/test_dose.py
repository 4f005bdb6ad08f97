"""H*(10) dose rate from GR1 spectra (`services/sensor_czt/dose.py`).

Independent references: the ICRP 74 fluence-to-H*(10) coefficients (the fit's targets), the
Cs-137 H*(10) rate constant Γ = 0.0927 µSv·m²/(MBq·h) (Cs-137 in equilibrium with Ba-137m,
vacuum, point source), and the Cs-137 emission lines of DDEP 2018 / ENSDF (NuDat 3). The detector
is the emulator's physical GR1 response model (efficiency of a 1 cm² face, peak-to-total,
Compton continuum), not the identification tables.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.sensor_czt.accumulator import Accumulator
from services.sensor_czt.dose import (
    FIT_RANGE_KEV,
    G_COEFFICIENTS,
    G_ORDER,
    ICRP74_H10_PER_FLUENCE,
    DoseFunction,
    fit_g,
    icrp74_h10,
)
from services.sim.gamma_response import EventSampler, GammaLine, expected_spectrum, gr1_czt
from shared.devices.gr1.protocol import DEAD_TIME_PER_EVENT_S, DEFAULT_LLD_CHANNEL

CS137_GAMMA_CONSTANT = 0.0927
"""µSv·m²/(MBq·h), H*(10) of Cs-137 + Ba-137m."""
CS137_LINES = ((661.657, 0.8510), (32.1, 0.056), (36.4, 0.0135))
"""(keV, photons per decay): Ba-137m's gamma and Ba K x-rays, DDEP 2018 / ENSDF."""


def _response(energy_keV: float, fluence_rate: float = 1.0) -> np.ndarray:
    detector = gr1_czt()
    rows = expected_spectrum(detector, [GammaLine(energy_keV, fluence_rate)]).total_cps
    rows[:DEFAULT_LLD_CHANNEL] = 0.0  # the GR1 does not report events below its LLD
    return rows


def _table() -> tuple[np.ndarray, np.ndarray]:
    table = np.asarray(ICRP74_H10_PER_FLUENCE)
    keep = (table[:, 0] >= FIT_RANGE_KEV[0]) & (table[:, 0] <= FIT_RANGE_KEV[1])
    return table[keep, 0], table[keep, 1]


def test_g_reproduces_icrp74_through_the_gr1_response() -> None:
    energies, h10 = _table()
    g = DoseFunction(gr1_czt().energy_cal_keV).g_per_channel_psv
    for energy, expected in zip(energies, h10, strict=True):
        dose = float(_response(energy) @ g)  # pSv per unit fluence
        assert dose == pytest.approx(expected, rel=0.05), f"{energy} keV"


def test_shipped_coefficients_are_the_fit() -> None:
    """The table in dose.py is what tools/fit_gr1_dose.py produces from the model today."""
    energies, h10 = _table()
    rows = np.stack([_response(e) for e in energies])
    channel_energies = gr1_czt().energy_keV(np.arange(4096))
    refit = fit_g(rows, channel_energies, h10, G_ORDER)
    assert np.allclose(refit, G_COEFFICIENTS, rtol=1e-6, atol=1e-9)


def test_icrp74_interpolation_at_the_table_points() -> None:
    assert icrp74_h10(600.0) == pytest.approx(3.44)
    assert 3.44 < icrp74_h10(661.657) < 4.38


@pytest.mark.parametrize(("activity_mbq", "distance_m"), [(100.0, 1.0), (400.0, 3.0)])
def test_cs137_field_dose_rate_matches_the_gamma_constant(
    activity_mbq: float, distance_m: float
) -> None:
    """A Cs-137 point source of known activity at a known distance: the dose rate the CZT
    windows report from their spectra against Γ·A/d²."""
    area_cm2 = 4.0 * math.pi * (distance_m * 100.0) ** 2
    lines = [
        GammaLine(energy, activity_mbq * 1e6 * yield_ / area_cm2)  # photons/s on the 1 cm² face
        for energy, yield_ in CS137_LINES
    ]
    detector = gr1_czt()
    spectrum = expected_spectrum(detector, lines).total_cps
    spectrum[:DEFAULT_LLD_CHANNEL] = 0.0
    sampler = EventSampler(spectrum, np.random.default_rng(7))
    window_ns = 100_000_000
    acc = Accumulator(
        uas_id="uas1",
        sensor_id="czt-1",
        start_t_ns=0,
        energy_cal_keV=detector.energy_cal_keV,
        window_ns=window_ns,
        dead_time_s=DEAD_TIME_PER_EVENT_S,
        dose=True,
    )
    batches = []
    for k in range(600):  # 60 s
        _, channels = sampler.sample(window_ns * 1e-9)
        batches += acc.add(channels, k * window_ns + window_ns // 2)
    batches += acc.flush(600 * window_ns)
    live = sum(b.live_time_s for b in batches)
    dose = sum(b.dose_rate_usv_h * b.live_time_s for b in batches) / live
    unc = math.sqrt(sum((b.dose_rate_unc_usv_h * b.live_time_s) ** 2 for b in batches)) / live
    expected = CS137_GAMMA_CONSTANT * activity_mbq / distance_m**2
    assert unc < 0.02 * expected  # counting statistics are not what is tested here
    assert dose == pytest.approx(expected, rel=0.06)


def test_dose_scales_with_counts_and_live_time() -> None:
    dose = DoseFunction((0.0, 0.75))
    counts = np.zeros(4096, dtype=np.int64)
    counts[882] = 100  # 661.5 keV
    one, unc = dose.rate_usv_h(counts, 1.0)
    assert one > 0 and unc == pytest.approx(one / 10.0)
    assert dose.rate_usv_h(2 * counts, 1.0)[0] == pytest.approx(2 * one)
    assert dose.rate_usv_h(counts, 2.0)[0] == pytest.approx(one / 2)
    assert dose.rate_usv_h(counts, 0.0) == (0.0, 0.0)


def test_a_window_without_a_dose_function_says_so() -> None:
    acc = Accumulator(uas_id="uas1", sensor_id="czt-1", start_t_ns=0, energy_cal_keV=(0.0, 0.75))
    (batch,) = acc.add(np.array([100, 200]), 150_000_000)
    assert batch.dose_rate_usv_h == -1.0
