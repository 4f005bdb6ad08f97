"""Hostile but well-typed messages reaching the ground station's products.

Every message here decodes (it is within the schema's bounds), yet is extreme: a spectrum
whose calibration overflows, measurements a thousand km away or with 1e18 counts in no live
time, fixes at the poles. The station records them and `finish` writes the products; a product
that cannot be made from them is skipped and named in `metrics.json`, nothing escapes, and
the mission's sane measurements still give their products.
"""

from __future__ import annotations

import asyncio
import json
import tempfile
from pathlib import Path
from typing import Any

import msgspec
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from shared import keys
from shared.messages import (
    FusedMeasurement,
    Message,
    NavFix,
    PeakReport,
    PsdSummary,
    Spectrum,
    SwarmState,
)
from shared.spectra import read_spectrum
from tests.services.ground_station.synthetic import mission, spiral_recording
from tests.strategies import messages

from .conftest import EXAMPLES, TIMEOUT_S, fuzz_settings

pytestmark = pytest.mark.timeout(max(TIMEOUT_S, 300))

PRODUCT_INPUTS = (FusedMeasurement, NavFix, Spectrum, PeakReport, PsdSummary, SwarmState)


class _QuietMesh:
    async def get(self, _selector: str, _type: Any, **_: Any) -> list[Any]:
        return []

    def count(self, name: str, n: int = 1) -> None:
        pass


def _key(message: Message) -> str:
    f = "test"
    uas = getattr(message, "uas_id", "uas0")
    sensor = getattr(message, "sensor_id", "czt-A1")
    if isinstance(message, FusedMeasurement):
        return keys.fused(f, uas)
    if isinstance(message, NavFix):
        return keys.nav_fix(f, uas)
    if isinstance(message, Spectrum):
        return keys.sensor_spectrum(f, uas, sensor)
    if isinstance(message, PeakReport):
        return keys.sensor_peaks(f, uas, sensor)
    if isinstance(message, PsdSummary):
        return keys.sensor_psd(f, uas, sensor)
    return keys.swarm_state(f)


_SANE = spiral_recording(duration_s=10.0, clyc=True, spectra=True)


def _finish(hostile: list[Message], with_sane: bool) -> dict[str, Any]:
    """Record the hostile messages (and a sane short mission), finish, return metrics."""
    with tempfile.TemporaryDirectory(prefix="fuzz-products-") as tmp:
        out = Path(tmp)
        station = GroundStation(_QuietMesh(), mission(), out, ProductOptions())  # type: ignore[arg-type]
        sane = (
            [m for per in _SANE.fused.values() for m in per.values()]
            + [f for fixes in _SANE.fixes.values() for f in fixes]
            if with_sane
            else []
        )
        for message in [*sane, *hostile]:
            station.record(_key(message), message)
        asyncio.run(station.finish())
        listed = json.loads((out / "products.json").read_text())
        metrics = json.loads((out / "metrics.json").read_text())
        assert "metrics.json" in listed and "mission.mcap" in listed
        if with_sane:
            assert metrics["fused_measurements"] >= len(_SANE.sorted_fused())
            assert "track.csv" in listed and "measurements.csv" in listed
        for n42 in out.glob("spectra/*.n42"):
            read_spectrum(n42)  # every N42 written reads back (no unusable calibration in it)
        return metrics


def _spectrum(cal: list[float], counts: int = 64) -> Spectrum:
    return Spectrum(
        t_ns=1, seq=0, uas_id="uas0", sensor_id="czt-A1", real_time_s=1e18, live_time_s=0.0,
        counts=[2**32 - 1] * counts, energy_cal_keV=cal, fwhm_model_keV=[1e18, -1e18, 1e18],
    )  # fmt: skip


_EXTREME_CAL = [_spectrum([0.0, 1e18, 1e18]), _spectrum([-1e18, 1e-18]), _spectrum([1e18])]


def test_extreme_calibrations_and_sane_measurements() -> None:
    metrics = _finish(_EXTREME_CAL, with_sane=True)
    assert metrics["map"]["n_measurements"] > 0  # the sane mission still has its map


def test_extreme_measurements_far_away_and_empty() -> None:
    base = _SANE.sorted_fused()[0]
    far = [
        msgspec.structs.replace(
            base,
            seq=10_000 + k,
            east_m=sign * 1e7,
            north_m=-sign * 1e7,
            gross_counts=2**64 - 1,
            live_time_s=t,
            gross_rate_cps=1e18,
        )
        for k, (sign, t) in enumerate([(1.0, 0.0), (-1.0, 1e-12), (1.0, 1e18)])
    ]
    fix = next(iter(_SANE.fixes.values()))[0]
    poles = [
        msgspec.structs.replace(fix, seq=90_000 + k, lat_deg=lat, lon_deg=lon, alt_m=1e5)
        for k, (lat, lon) in enumerate([(90.0, 180.0), (-90.0, -180.0)])
    ]
    _finish([*far, *poles], with_sane=True)
    _finish([*far, *poles], with_sane=False)


@st.composite
def _hostile_batch(draw: st.DrawFn) -> list[Message]:
    return draw(
        st.lists(st.one_of(*(messages(t) for t in PRODUCT_INPUTS)), min_size=1, max_size=12)
    )


@settings(fuzz_settings, max_examples=max(5, EXAMPLES // 8))
@given(_hostile_batch())
@example(_EXTREME_CAL)
def test_any_valid_messages_give_products(batch: list[Message]) -> None:
    _finish(batch, with_sane=False)
