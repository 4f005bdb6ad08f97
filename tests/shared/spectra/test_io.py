"""Readers validate; the N42-2012 writer round-trips."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.spectra import (
    EnergyCalibration,
    ResolutionModel,
    Spectrum,
    analyze,
    read_spectrum,
    write_n42,
)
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


@settings(max_examples=150, derandomize=True, deadline=None)
@given(st.binary(max_size=600))
def test_fuzz_bytes_never_crash_the_reader(tmp_path_factory, data: bytes) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "x.spe"
    path.write_bytes(data)
    try:
        read_spectrum(path)
    except SpectrumFileError as exc:
        assert str(path) in str(exc)


@settings(max_examples=40, derandomize=True, deadline=None)
@given(st.lists(st.integers(0, 10**6), min_size=16, max_size=300), st.sampled_from(["czt", "hpge"]))
def test_fuzz_counts_never_crash_analyze(counts: list[int], detector: str) -> None:
    sp = Spectrum(np.array(counts, float), 10.0, 10.0, calibration=EnergyCalibration.linear(3.0))
    result = analyze(sp, detector).to_dict()
    assert all(0.0 <= n["confidence"] <= 1.0 for n in result["nuclides"])


_N42 = (
    '<?xml version="1.0"?><RadInstrumentData xmlns="http://physics.nist.gov/N42/2011/N42">'
    '<EnergyCalibration id="c"><CoefficientValues>{cal}</CoefficientValues></EnergyCalibration>'
    "<RadMeasurement><MeasurementClassCode>Foreground</MeasurementClassCode>"
    "<RealTimeDuration>{real}</RealTimeDuration>"
    '<Spectrum energyCalibrationReference="c"><LiveTimeDuration>PT10S</LiveTimeDuration>'
    '<ChannelData compressionCode="{comp}">{data}</ChannelData></Spectrum>'
    "</RadMeasurement></RadInstrumentData>"
)
_GOOD = {"cal": "0 3", "real": "PT11S", "comp": "None", "data": " ".join(["5"] * 32)}


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("cal", "0 0", "gain"),
        ("cal", "0 nan", "finite"),
        ("real", "11 seconds", "duration"),
        ("data", "1 2 x 4", "non-number"),
        ("data", " ".join(["-1"] * 32), "negative"),
        ("comp", "CountedZeroes", "out of range"),
        ("data", "5 0", "16 channels"),
    ],
)
def test_bad_n42_fields_name_the_problem(tmp_path, field: str, value: str, needle: str) -> None:
    fields = dict(_GOOD)
    fields[field] = value
    if field == "comp":
        fields["data"] = "5 0 999999999"
    path = tmp_path / "bad.n42"
    path.write_text(_N42.format(**fields))
    with pytest.raises(SpectrumFileError) as err:
        read_spectrum(path)
    assert needle in str(err.value)


def test_good_n42_template_reads(tmp_path) -> None:
    path = tmp_path / "good.n42"
    path.write_text(_N42.format(**_GOOD))
    sp = read_spectrum(path)
    assert sp.n_channels == 32 and sp.live_time_s == 10.0 and sp.real_time_s == 11.0
