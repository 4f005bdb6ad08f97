"""The ground station's source estimate: channels, binning, exclusions, and the fit itself.

Test data: `synthetic.spiral_recording` draws Poisson counts from a point source's 1/d² law
written out in the test helper, here with air attenuation exp(−μd), μ = 0.0093 /m at 662 keV
(NIST XCOM for dry air, ρ = 1.205 kg/m³) — not from the estimator's model code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.ground_station.source_products import SourceOptions, final_sources
from services.ground_station.sources import (
    ChannelBins,
    EstimateOptions,
    SourceInputs,
    canonical_nuclides,
    measurement_channels,
    measurement_offset_vars,
    measurement_offsets,
    roi_nuclide,
)
from shared.messages import FusedMeasurement, RoiCounts
from tests.services.ground_station.synthetic import (
    BACKGROUND_CPS,
    HEIGHT_M,
    SOURCE_M,
    STRENGTH_CPS_1M,
    spiral_recording,
)

AIR_MU_662_PER_M = 0.0093


def attenuated_rate(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    d = np.sqrt((east - SOURCE_M[0]) ** 2 + (north - SOURCE_M[1]) ** 2 + HEIGHT_M**2)
    return STRENGTH_CPS_1M * np.exp(-AIR_MU_662_PER_M * d) / d**2 + BACKGROUND_CPS


def _fused(**changes: object) -> FusedMeasurement:
    base: dict[str, object] = dict(
        t_ns=1, seq=0, uas_id="u1", sensor_id="czt-A1", batch_seq=0, duration_ns=100_000_000,
        live_time_s=0.1, gross_counts=10, gross_rate_cps=100.0, lat_deg=36.0, lon_deg=-115.0,
        alt_m=710.0, east_m=1.0, north_m=2.0, up_m=10.0, pos_unc_m=0.02, fix="rtk_fixed",
        rois=[
            RoiCounts(name="cs137_662", lo_keV=640, hi_keV=684, counts=4, rate_cps=40.0),
            RoiCounts(name="co60_1173", lo_keV=1150, hi_keV=1196, counts=1, rate_cps=10.0),
            RoiCounts(name="co60_1332", lo_keV=1308, hi_keV=1356, counts=2, rate_cps=20.0),
            RoiCounts(name="mystery", lo_keV=1, hi_keV=2, counts=9, rate_cps=90.0),
        ],
    )  # fmt: skip
    base.update(changes)
    return FusedMeasurement(**base)  # type: ignore[arg-type]


def test_channels_of_a_measurement() -> None:
    assert roi_nuclide("cs137_662") == "Cs137" and roi_nuclide("k40_1461") == "K40"
    assert roi_nuclide("mystery") is None
    assert measurement_channels(_fused()) == {"gross": 10, "Cs137": 4, "Co60": 3}
    clyc = _fused(sensor_id="clyc-B2", neutron_counts=5, rois=[])
    assert measurement_channels(clyc) == {"neutron": 5}
    assert canonical_nuclides(["Cs-137", "co60", "Unobtainium"]) == {"Cs137", "Co60"}


def _net(name: str, counts: int, net: float, var: float = 5.0) -> RoiCounts:
    lo = {"cs137_662": 640, "co60_1173": 1150, "co60_1332": 1308}[name]
    return RoiCounts(
        name=name, lo_keV=lo, hi_keV=lo + 45, counts=counts, rate_cps=counts / 0.1,
        net_counts=net, net_var=var, net_rate_cps=net / 0.1,
    )  # fmt: skip


def test_nuclide_channels_carry_the_continuum_as_offset() -> None:
    rois = [_net("cs137_662", 9, 2.5), _net("co60_1173", 4, 3.0), _net("co60_1332", 5, 1.0)]
    m = _fused(rois=rois)
    assert measurement_channels(m) == {"gross": 10, "Cs137": 9, "Co60": 9}
    assert measurement_offsets(m) == {"gross": 0.0, "Cs137": 6.5, "Co60": 5.0}
    # A net above the counts (the side windows fell below the ROI): the offset is clipped at 0.
    assert measurement_offsets(_fused(rois=[_net("cs137_662", 2, 4.0)]))["Cs137"] == 0.0
    # A measured net of exactly 0 has a variance: all 9 counts are continuum.
    assert measurement_offsets(_fused(rois=[_net("cs137_662", 9, 0.0)]))["Cs137"] == 9.0
    clyc = _fused(sensor_id="clyc-B2", neutron_counts=5, rois=[])
    assert measurement_offsets(clyc) == {"neutron": 0.0}


def test_nuclide_channels_carry_the_continuums_variance() -> None:
    # net_var = counts + the side windows' share: that share is the continuum's variance.
    rois = [
        _net("cs137_662", 9, 2.5, var=15.5),
        _net("co60_1173", 4, 3.0, var=5.0),
        _net("co60_1332", 5, 1.0, var=8.0),
    ]
    assert measurement_offset_vars(_fused(rois=rois)) == {"gross": 0.0, "Cs137": 6.5, "Co60": 4.0}
    # float rounding below the counts is clipped; a sensor without net counts adds nothing
    assert measurement_offset_vars(_fused(rois=[_net("cs137_662", 9, 9.0, var=8.9)]))["Cs137"] == 0
    assert measurement_offset_vars(_fused()) == {"gross": 0.0, "Cs137": 0.0, "Co60": 0.0}


def test_sensors_without_net_counts_give_offset_zero() -> None:
    # `_fused` ROIs leave every net field at 0 with counts > 0, as older sensors send them.
    assert measurement_offsets(_fused()) == {"gross": 0.0, "Cs137": 0.0, "Co60": 0.0}


def test_offsets_are_binned_with_their_channel() -> None:
    inputs = SourceInputs(cell_m=0.5, max_bins=100)
    inputs.add(_fused(rois=[_net("cs137_662", 9, 2.5, var=12.0)]))
    inputs.add(_fused(seq=1, east_m=1.1, rois=[_net("cs137_662", 7, 6.0, var=11.0)]))
    inputs.add(_fused(seq=2, east_m=20.0, rois=[_net("cs137_662", 3, 1.0, var=4.0)]))
    inputs.add(_fused(seq=3, fix="rtk_float", rois=[_net("cs137_662", 50, 0.0)]))
    cs = inputs.snapshot()["Cs137"]
    assert sorted(zip(cs.counts.tolist(), cs.offset_counts.tolist(), strict=True)) == [
        (3.0, 2.0),
        (16.0, 7.5),
    ]
    assert inputs.snapshot()["gross"].offset_counts.tolist() == [0.0, 0.0]
    coarse = inputs.snapshot(max_bins=1)["Cs137"]
    assert coarse.offset_counts.tolist() == [9.5]


def test_non_rtk_and_stale_measurements_are_excluded_and_counted() -> None:
    inputs = SourceInputs(cell_m=0.5, max_bins=100)
    inputs.add(_fused())
    inputs.add(_fused(seq=1, fix="rtk_float"))
    inputs.add(_fused(seq=2, stale=True))
    inputs.add(_fused(seq=3, fix="3d", east_m=50.0))
    gross = inputs.snapshot()["gross"]
    assert gross.counts.tolist() == [10.0]
    assert gross.n_excluded == 3 and gross.n_measurements == 1


def test_bins_are_capped_and_keep_every_count() -> None:
    rng = np.random.default_rng(3)
    bins = ChannelBins(cell_m=0.1, max_bins=300)
    east, north = rng.uniform(-50, 50, 5000), rng.uniform(-50, 50, 5000)
    counts = rng.poisson(3.0, 5000)
    for e, n, c in zip(east, north, counts, strict=True):
        bins.add(float(e), float(n), 10.0, 0.1, int(c))
    data = bins.arrays()
    assert len(data.counts) <= 300 and bins.cell_m > 0.1
    assert data.counts.sum() == counts.sum()
    assert data.live_time_s.sum() == pytest.approx(500.0)
    weighted_east = (data.east_m * data.live_time_s).sum() / data.live_time_s.sum()
    assert weighted_east == pytest.approx(east.mean())


def test_the_final_estimate_finds_the_source() -> None:
    rec = spiral_recording(duration_s=90.0, clyc=False, spectra=False, rate=attenuated_rate)
    options = SourceOptions(EstimateOptions(source_plane_up_m=10.0 - HEIGHT_M))
    final = final_sources(rec, options)
    assert final.reported == ["gross"]  # nothing identified: the gross channel, no nuclide
    assert len(final.entries) == 1
    best = final.entries[0]
    assert best["nuclide"] is None and best["channel"] == "gross"
    error = math.hypot(best["east_m"] - SOURCE_M[0], best["north_m"] - SOURCE_M[1])
    assert error < 0.3
    assert best["strength_cps_at_1m"] == pytest.approx(STRENGTH_CPS_1M, rel=0.05)
    assert best["ellipse_95"]["major_m"] > best["ellipse_95"]["minor_m"] > 0
    assert final.status() == {"gross": "ok", "Cs137": "ok"}


def test_roi_windows_come_from_the_czt_only() -> None:
    """The CLYC's wider ROIs of the same lines are not CZT windows: calibrating the CZT channel
    on them too counted each line twice and halved the strengths."""
    inputs = SourceInputs()
    inputs.add(_fused())
    clyc_roi = RoiCounts(name="cs137_662", lo_keV=612, hi_keV=711, counts=9, rate_cps=90.0)
    inputs.add(_fused(sensor_id="clyc-E1", rois=[clyc_roi]))
    assert inputs.roi_windows_keV["Cs137"] == {(640, 684)}


def test_overlapping_windows_are_one_roi() -> None:
    from services.ground_station.sources import same_roi_windows

    groups = same_roi_windows([(1300.0, 1364.0), (1145.0, 1202.0), (1150.0, 1196.0)])
    assert groups == [[(1145.0, 1202.0), (1150.0, 1196.0)], [(1300.0, 1364.0)]]
    assert same_roi_windows([]) == []
