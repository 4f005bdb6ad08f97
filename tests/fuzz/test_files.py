"""File loaders: configs, scenarios, missions and spectra. Mutated valid files and random bytes
give a value or the loader's own error type, which names the file; nothing else escapes."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from services.fusion.align import FusionConfig
from shared.config import ConfigError, load_config
from shared.mission import load_mission
from shared.scenario import ScenarioError, load_scenario
from shared.spectra import EnergyCalibration, Spectrum, read_spectrum
from shared.spectra.io import SpectrumFileError, write_n42

from .conftest import TIMEOUT_S, fuzz_settings, mutated

pytestmark = pytest.mark.timeout(TIMEOUT_S)

SCENARIOS = Path(str(resources.files("services.sim") / "scenarios"))
_CONTOUR = (SCENARIOS / "cs137_contour.toml").read_bytes()
_MISSION = b"""fleet_id = "f"
mission_id = "m1"
mode = "contour"
datum_lat_deg = 36.1
datum_lon_deg = -115.1
datum_alt_m = 600.0
altitude_m = 10.0
contour_cps = 120.0
max_speed_mps = 2.0
on_abort = "rtl"

[geofence]
min_east_m = -50.0
min_north_m = -50.0
max_east_m = 50.0
max_north_m = 50.0
max_up_m = 40.0
"""
_FUSION = b'uas_id = "u1"\nmax_gap_ns = 250000000\nmax_wait_ns = 500000000\n'


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz-files")


def _write(workdir: Path, name: str, data: bytes) -> Path:
    path = workdir / name
    path.write_bytes(data)
    return path


def test_the_seeds_are_valid(workdir: Path) -> None:
    """Mutations start from files that load, so they reach the validation behind the parser."""
    assert load_config(FusionConfig, _write(workdir, "c.toml", _FUSION)).uas_id == "u1"
    load_scenario(_write(workdir, "s.toml", _CONTOUR))
    assert load_mission(_write(workdir, "m.toml", _MISSION)).mission_id == "m1"
    for name, data in _spectra(workdir).items():
        assert read_spectrum(_write(workdir, name, data)).counts.sum() > 0


@fuzz_settings
@given(st.one_of(st.binary(max_size=300), mutated(_FUSION)))
def test_config_loader(workdir: Path, data: bytes) -> None:
    path = _write(workdir, "c.toml", data)
    try:
        load_config(FusionConfig, path)
    except ConfigError as error:
        assert str(path) in str(error)


@fuzz_settings
@given(mutated(_CONTOUR, max_ops=4))
def test_scenario_loader(workdir: Path, data: bytes) -> None:
    path = _write(workdir, "s.toml", data)
    try:
        load_scenario(path)
    except ScenarioError as error:
        assert str(path) in str(error)


@fuzz_settings
@given(st.one_of(st.binary(max_size=200), mutated(_MISSION, max_ops=4)))
def test_mission_loader(workdir: Path, data: bytes) -> None:
    path = _write(workdir, "m.toml", data)
    try:
        load_mission(path)
    except ConfigError as error:
        assert str(error)


def _spectra(workdir: Path) -> dict[str, bytes]:
    counts = np.random.default_rng(3).poisson(20.0, 256).astype(float)
    spectrum = Spectrum(counts, 60.0, 61.0, calibration=EnergyCalibration.linear(3.0))
    n42 = workdir / "seed.n42"
    write_n42(n42, spectrum)
    spe = (
        "$SPEC_ID:\nseed\n$MEAS_TIM:\n60 61\n$DATA:\n0 15\n"
        + "\n".join(str(int(c)) for c in counts[:16])
        + "\n$ENER_FIT:\n0.0 3.0\n"
    )
    csv = "channel,counts\n" + "\n".join(f"{i},{int(c)}" for i, c in enumerate(counts[:32]))
    return {"x.n42": n42.read_bytes(), "x.spe": spe.encode(), "x.csv": csv.encode()}


@pytest.mark.parametrize("name", ["x.n42", "x.spe", "x.csv"])
def test_spectrum_readers(workdir: Path, name: str) -> None:
    seed = _spectra(workdir)[name]

    @fuzz_settings
    @given(st.one_of(mutated(seed, max_ops=8), st.binary(max_size=200)))
    @example(b"<?xml version='1.0' encoding='ttf-8'?>")  # found by a long run: LookupError
    def run(data: bytes) -> None:
        path = _write(workdir, f"fuzz-{name}", data)
        try:
            read_spectrum(path)
        except SpectrumFileError as error:
            assert str(path) in str(error)

    run()
