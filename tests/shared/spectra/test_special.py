"""The numpy replacements of scipy (erf, the deviation-pair spline) and the import footprint.

scipy is a project dependency, so it serves here as the reference the replacements must
match to rounding; the onboard path itself must not import it.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.special import erf as sp_erf
from scipy.special import erfc as sp_erfc

from shared.spectra.model import EnergyCalibration
from shared.spectra.special import erf, erfc

X = np.concatenate(
    [
        np.linspace(-30.0, 30.0, 60001),
        np.geomspace(1e-300, 1e-3, 50),
        [0.0, -0.0, 1.0, -1.0, 6.0, -6.0, 8.0, -8.0, 26.6, 27.0, np.inf, -np.inf],
    ]
)


@pytest.mark.parametrize(("ours", "ref"), [(erf, sp_erf), (erfc, sp_erfc)])
def test_error_functions_match_scipy_to_rounding(ours, ref) -> None:
    got, want = ours(X), ref(X)
    scale = np.maximum(np.abs(want), 1e-300)
    assert np.all((np.abs(got - want) / scale <= 2e-15) | (np.abs(got - want) <= 1e-300))


def test_error_functions_keep_shape_nan_and_scalars() -> None:
    grid = X[:600].reshape(20, 30)[:, ::3]  # non-contiguous 2-D input
    np.testing.assert_array_equal(erf(grid), sp_erf(grid))
    assert erf(grid).shape == (20, 10)
    assert np.isnan(erf(np.nan)) and np.isnan(erfc(np.nan))
    assert float(erf(0.5)) == pytest.approx(float(sp_erf(0.5)), rel=1e-15)
    assert erf(1e-310) == pytest.approx(2.0 / np.sqrt(np.pi) * 1e-310, rel=1e-12)


PAIRS = ((0.0, 0.0), (122.0, -1.5), (662.0, 2.0), (1460.0, -0.5), (2614.0, 1.0))


@pytest.mark.parametrize("pairs", [PAIRS, PAIRS[:3], PAIRS[1:3]])
def test_deviation_pairs_follow_a_natural_cubic_spline(pairs) -> None:
    cal = EnergyCalibration((5.0, 0.7, 1e-6), pairs)
    x = np.linspace(-20.0, 4200.0, 5001)
    e_poly = np.polynomial.polynomial.polyval(x, cal.coeffs)
    knots, offsets = np.array(pairs).T
    spline = CubicSpline(knots, offsets, bc_type="natural")
    inside = (e_poly >= knots[0]) & (e_poly <= knots[-1])
    ends = np.where(e_poly < knots[0], offsets[0], offsets[-1])
    want = e_poly + np.where(inside, spline(e_poly), ends)
    np.testing.assert_allclose(cal.energy(x), want, rtol=0, atol=1e-9)
    slope_poly = np.polynomial.polynomial.polyval(x, np.polynomial.polynomial.polyder(cal.coeffs))
    want_slope = slope_poly * (1.0 + np.where(inside, spline(e_poly, 1), 0.0))
    np.testing.assert_allclose(cal.slope(x), want_slope, rtol=1e-12, atol=1e-12)
    # The spline passes through the pairs themselves.
    at = cal.channel(knots[(knots > 5.0)], 6000)
    np.testing.assert_allclose(cal.energy(at), knots[knots > 5.0], atol=1e-6)


def test_single_deviation_pair_is_a_constant_offset() -> None:
    cal = EnergyCalibration((0.0, 1.0), ((500.0, 3.0),))
    np.testing.assert_array_equal(cal.energy(np.array([10.0, 1000.0])), [13.0, 1003.0])
    np.testing.assert_array_equal(cal.slope(np.array([10.0, 1000.0])), [1.0, 1.0])


def test_onboard_import_path_does_not_load_scipy() -> None:
    """scipy costs an onboard service 25–75 MB of its 80 MB; the analysis must not pull it."""
    code = "import sys, shared.spectra; print([m for m in sys.modules if m.startswith('scipy')])"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "[]"
