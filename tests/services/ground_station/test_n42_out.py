"""N42 output edge cases: no or bad calibration, too few channels, calibration convention."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.ground_station.n42_out import edge_calibration, write_spectra
from services.ground_station.recording import Recording
from shared.messages import Spectrum
from shared.spectra import read_spectrum


def _spectrum(uas: str, sensor: str, n: int, cal: list[float]) -> Spectrum:
    return Spectrum(
        t_ns=1, seq=0, uas_id=uas, sensor_id=sensor, real_time_s=5.0, live_time_s=4.0,
        counts=[3] * n, energy_cal_keV=cal,
    )  # fmt: skip


def test_uncalibrated_and_bad_spectra(tmp_path: Path) -> None:
    rec = Recording()
    rec.add(_spectrum("u0", "clyc-X", 64, []))  # CLYC before its self-calibration
    rec.add(_spectrum("u1", "czt-Y", 64, [0.0, -1.0]))  # decreasing: not a calibration
    rec.add(_spectrum("u2", "czt-Z", 8, [0.0, 3.0]))  # too few channels for a spectrum
    written = write_spectra(rec, tmp_path, "m1")
    assert [w.path.name for w in written] == ["u0_clyc-X.n42", "u1_czt-Y.n42"]
    for w in written:
        back = read_spectrum(w.path)
        assert back.calibration is None and back.counts.sum() == 192
        assert back.live_time_s == pytest.approx(4.0)
        assert back.detector_kind in {"CLYC", "CZT"}


def test_channel_index_polynomial_becomes_edge_coordinates() -> None:
    cal = edge_calibration([1.0, 2.0, 0.01], 1024)  # E(ch) = 1 + 2ch + 0.01ch² at channel centres
    assert cal is not None
    for ch in (0, 10, 100):
        assert cal.energy(ch + 0.5) == pytest.approx(1 + 2 * ch + 0.01 * ch * ch)
    assert edge_calibration([], 1024) is None
