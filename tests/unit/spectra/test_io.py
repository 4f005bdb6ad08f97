"""Readers validate; the N42-2012 writer round-trips."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, ResolutionModel, Spectrum, read_spectrum, write_n42
from shared.spectra.io import GeoPosition, SpectrumFileError


def test_n42_round_trip(tmp_path) -> None:
    counts = np.arange(64, dtype=float)
    sp = Spectrum(
        counts,
        10.0,
        11.0,
        1_700_000_000_000_000_000,
        EnergyCalibration((1.0, 0.5, 1e-6)),
        ResolutionModel(1.0, 0.2),
        "CZT",
    )
    path = tmp_path / "s.n42"
    write_n42(path, sp, GeoPosition(47.1, 8.5, 430.0))
    back = read_spectrum(path)
    assert np.array_equal(back.counts, counts)
    assert back.live_time_s == pytest.approx(10.0) and back.real_time_s == pytest.approx(11.0)
    assert back.calibration.coeffs == pytest.approx(sp.calibration.coeffs)
    assert back.start_t_ns == sp.start_t_ns
    assert float(back.resolution.fwhm_keV(662)) == pytest.approx(float(sp.resolution.fwhm_keV(662)))
    assert b"<LatitudeValue>47.10000000</LatitudeValue>" in path.read_bytes()


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"<RadInstrumentData",
        b"\x00\x01\x02garbage",
        b"$DATA:\n0 3\n1 2\n",
        b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "b">]><x/>',
        b"<Foo/>",
        b"a,b\n1,2\n",
    ],
)
def test_garbage_gives_clear_error(tmp_path, content: bytes) -> None:
    path = tmp_path / "bad.n42"
    path.write_bytes(content)
    with pytest.raises(SpectrumFileError) as err:
        read_spectrum(path)
    assert str(path) in str(err.value)


def test_csv_energy_column(tmp_path) -> None:
    e = 0.75 * (np.arange(100) + 0.5)
    path = tmp_path / "s.csv"
    path.write_text("energy,counts\n" + "\n".join(f"{x},{i}" for i, x in enumerate(e)))
    sp = read_spectrum(path)
    assert sp.calibration.energy(10.5) == pytest.approx(0.75 * 10.5, abs=1e-6)


def test_cli_error_line_and_exit_code(tmp_path) -> None:
    good = tmp_path / "good.n42"
    rng = np.random.default_rng(1)
    write_n42(
        good,
        Spectrum(rng.poisson(50, 1024).astype(float), 60.0, 60.0, 0, EnergyCalibration.linear(3.0)),
    )
    bad = tmp_path / "bad.spe"
    bad.write_text("nonsense")
    out = subprocess.run(
        [sys.executable, "-m", "services", "spectrum", "analyze", "--json", str(bad), str(good)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    lines = [json.loads(x) for x in out.stdout.splitlines()]
    assert out.returncode == 1
    assert lines[0]["path"] == str(bad) and "error" in lines[0]
    assert lines[1]["path"] == str(good) and "peaks" in lines[1] and "nuclides" in lines[1]
