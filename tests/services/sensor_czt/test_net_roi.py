"""Net photopeak counts: ROI minus the linear continuum from the side windows.

Test data: an analytic Gaussian peak of known area on a linear continuum (not the emulators'
detector model), Poisson-drawn; the net must find the known area, and its reported variance
must match the scatter over draws.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from services.sensor_czt.accumulator import Accumulator, Roi
from services.sensor_czt.net_roi import net_windows
from services.sensor_czt.roi_set import MAX_ROIS, RoiSet

CAL = (0.0, 0.75)
N_CH = 4096


def _expected(area: float, centre_keV: float, sigma_keV: float, a: float, b: float) -> np.ndarray:
    """Expected counts per channel: Gaussian peak of `area` plus a + b·E counts/keV."""
    edges = np.polynomial.polynomial.polyval(np.arange(N_CH + 1) - 0.5, CAL)
    peak = area * np.diff(ndtr((edges - centre_keV) / sigma_keV))
    mid = 0.5 * (edges[1:] + edges[:-1])
    return peak + np.maximum(a + b * mid, 0.0) * np.diff(edges)


def test_net_recovers_the_peak_area_and_its_variance() -> None:
    roi = Roi.around("cs137_662", 661.66, 12.0)
    windows = net_windows([roi], CAL, N_CH)
    # Continuum sloping down (Compton-like) under a 400-count peak.
    lam = _expected(400.0, 661.66, 12.0 / 2.3548, a=3.0, b=-0.002)
    rng = np.random.default_rng(5)
    nets, vars_ = [], []
    for _ in range(2000):
        _, net, var = windows.net(rng.poisson(lam))
        nets.append(net[0])
        vars_.append(var[0])
    nets_a = np.array(nets)
    # Peak within ±1.5 FWHM holds 99.7 % of the Gaussian; a tiny share sits in the sides.
    assert nets_a.mean() == pytest.approx(400.0 * 0.9993, rel=0.01)
    assert nets_a.var() == pytest.approx(np.mean(vars_), rel=0.1)


def test_net_of_a_pure_continuum_is_zero_on_average() -> None:
    windows = net_windows([Roi.around("co60_1332", 1332.49, 20.0)], CAL, N_CH)
    lam = _expected(0.0, 1332.49, 8.0, a=5.0, b=-0.003)
    rng = np.random.default_rng(2)
    nets = [windows.net(rng.poisson(lam))[1][0] for _ in range(1000)]
    assert abs(np.mean(nets)) < 4 * np.std(nets) / np.sqrt(len(nets))


def test_batch_carries_net_and_set_rois_takes_effect_in_the_open_window() -> None:
    acc = Accumulator(
        uas_id="uas0", sensor_id="czt-GR1A-0001", start_t_ns=0, energy_cal_keV=CAL,
        rois=[Roi.around("cs137_662", 661.66, 12.0)],
    )  # fmt: skip
    channels = np.full(50, round(661.66 / 0.75))  # 50 events in the peak, none beside it
    acc.add(channels, t_ns=10_000_000)
    acc.set_rois([*acc.rois, Roi.around("co60_1332", 1332.49, 20.0)])
    (batch,) = acc.flush(100_000_000)
    cs, co = batch.rois
    assert (cs.counts, cs.net_counts, cs.net_var) == (50, 50.0, 50.0)
    assert cs.net_rate_cps == pytest.approx(cs.rate_cps)
    assert (co.name, co.counts, co.net_counts) == ("co60_1332", 0, 0.0)


def test_roi_set_grows_once_per_nuclide_with_library_names() -> None:
    rois = RoiSet((("cs137_662", 661.66),))
    assert rois.add_nuclide("Cs137") == []  # its main line is there already
    assert sorted(rois.add_nuclide("Co60")) == ["co60_1173", "co60_1332"]
    version = rois.version
    assert rois.add_nuclide("Co60") == [] and rois.version == version
    assert "ir192_468" in rois.add_nuclide("Ir192")
    with pytest.raises(KeyError):
        rois.add_nuclide("Xx999")
    full = RoiSet([(f"r{k}", 100.0 + k) for k in range(MAX_ROIS)])
    with pytest.raises(ValueError, match="full"):
        full.add_nuclide("Co60")
