"""Hostile files at every file boundary: one clear error line naming the file, bounded memory,
a non-zero exit, and the good inputs of the same batch still processed.

The good spectrum is a real file (InterSpec's HPGe background, N42-2006, in the repository's
reference data); the hostile ones are the classic XML attacks (billion laughs, external
entities, a DOCTYPE hidden behind a comment or in UTF-16) and out-of-range numbers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from shared.config import ConfigError, load_config
from shared.mission import load_mission
from shared.scenario import ScenarioError, load_scenario
from shared.spectra import read_spectrum
from shared.spectra.io import SpectrumFileError

REPO = Path(__file__).resolve().parents[2]
GOOD_N42 = REPO.parent / "shared" / "data" / "spectra" / "interspec_background_HPGe.n42"
CONTOUR = REPO / "services" / "sim" / "scenarios" / "cs137_contour.toml"
PEAK_RSS_LIMIT_KB = 600 * 1024
"""A refused input must cost what an interpreter with numpy costs, not what it asks for."""

_N42_BODY = """<RadInstrumentData xmlns="http://physics.nist.gov/N42/2011/N42">
 <EnergyCalibration id="ec"><CoefficientValues>{cal}</CoefficientValues></EnergyCalibration>
 <RadMeasurement id="m"><MeasurementClassCode>Foreground</MeasurementClassCode>
  <RealTimeDuration>PT10S</RealTimeDuration>
  <Spectrum id="s" energyCalibrationReference="ec"><LiveTimeDuration>PT9S</LiveTimeDuration>
   <ChannelData>{counts}</ChannelData></Spectrum></RadMeasurement>
</RadInstrumentData>
"""
_COUNTS = " ".join(str(5 + (k % 7)) for k in range(64))
_LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
    + "".join(
        f'<!ENTITY lol{k} "{("&lol" + (str(k - 1) if k > 1 else "") + ";") * 10}">'
        for k in range(1, 10)
    )
    + "]>\n"
)


def _n42(cal: str = "0 3") -> str:
    return _N42_BODY.format(cal=cal, counts=_COUNTS)


HOSTILE_N42: dict[str, bytes] = {
    "billion_laughs.n42": (_LAUGHS + _n42().replace(_COUNTS, "&lol9;", 1)).encode(),
    "external_entity.n42": (
        '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
        + _n42().replace("<RealTimeDuration>", "<Remark>&x;</Remark><RealTimeDuration>", 1)
    ).encode(),
    "doctype_after_comment.n42": (
        '<?xml version="1.0"?>\n<!--' + "x" * 8000 + "-->\n"
        '<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">]>\n' + _n42()
    ).encode(),
    "doctype_utf16.n42": (
        '<?xml version="1.0" encoding="UTF-16"?>\n<!DOCTYPE r [<!ENTITY a "a">]>\n' + _n42()
    ).encode("utf-16"),
    "calibration_1e300.n42": _n42("0 1e300 1e300").encode(),
    "calibration_backwards.n42": _n42("0 3 -1").encode(),
}


def _run(*args: str, cwd: Path) -> tuple[int, str, str, int]:
    """Run `radswarm ARGS`; returns exit code, stdout, stderr and the child's peak RSS (kB)."""
    out_path, err_path = cwd / "stdout.txt", cwd / "stderr.txt"
    with out_path.open("wb") as out, err_path.open("wb") as err:
        process = subprocess.Popen(
            [sys.executable, "-m", "services", *args],
            cwd=cwd,
            stdout=out,
            stderr=err,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, out_path.read_text(), err_path.read_text(), usage.ru_maxrss


@pytest.mark.parametrize("name", sorted(HOSTILE_N42))
def test_hostile_n42_is_a_clear_error(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(HOSTILE_N42[name])
    with pytest.raises(SpectrumFileError) as caught:
        read_spectrum(path)
    message = str(caught.value)
    assert str(path) in message and "\n" not in message
    if "calibration" in name:
        assert "calibration" in message
    else:
        assert "DOCTYPE" in message


def test_utf16_n42_without_doctype_is_read(tmp_path: Path) -> None:
    """The encoding itself is fine: only the declarations are refused."""
    path = tmp_path / "utf16.n42"
    path.write_bytes(('<?xml version="1.0" encoding="UTF-16"?>\n' + _n42()).encode("utf-16"))
    spectrum = read_spectrum(path)
    assert spectrum.n_channels == 64 and spectrum.live_time_s == 9.0


def test_spectrum_analyze_isolates_each_file(tmp_path: Path) -> None:
    """Good files before and after the hostile ones are analysed; one error line per bad file."""
    bad = []
    for name, data in sorted(HOSTILE_N42.items()):
        (tmp_path / name).write_bytes(data)
        bad.append(name)
    paths = [str(GOOD_N42), *bad, str(GOOD_N42)]
    code, out, err, rss = _run("spectrum", "analyze", "--json", *paths, cwd=tmp_path)
    lines = [json.loads(line) for line in out.splitlines()]
    assert code == 1, err
    assert [r["path"] for r in lines] == paths
    assert "nuclides" in lines[0] and "nuclides" in lines[-1]
    assert all(set(r) == {"path", "error"} and "\n" not in r["error"] for r in lines[1:-1])
    assert "Traceback" not in err
    assert rss < PEAK_RSS_LIMIT_KB


def _deep_toml(depth: int = 100_000) -> str:
    return "a = " + "[" * depth + "]" * depth + "\n"


def test_deeply_nested_toml_is_a_config_error(tmp_path: Path) -> None:
    import msgspec

    class Anything(msgspec.Struct):
        a: object = None

    path = tmp_path / "deep.toml"
    path.write_text(_deep_toml())
    for load, error in (
        (lambda: load_config(Anything, path), ConfigError),
        (lambda: load_mission(path), ConfigError),
        (lambda: load_scenario(path), ScenarioError),
    ):
        with pytest.raises(error) as caught:
            load()
        assert str(path) in str(caught.value) and "nested too deeply" in str(caught.value)


def test_deeply_nested_override_is_a_config_error() -> None:
    import msgspec

    class Anything(msgspec.Struct):
        a: object = None

    with pytest.raises(ConfigError, match="nested too deeply"):
        load_config(Anything, None, ["a=" + "[" * 100_000 + "]" * 100_000])


COSTLY: dict[str, tuple[tuple[tuple[str, str], ...], str]] = {
    "duration.toml": ((("duration_s = 150.0", "duration_s = 1e7"),), "steps"),
    "dt.toml": ((("dt_s = 0.05", "dt_s = 1e-9"),), "steps"),
    "window.toml": ((("window_s = 0.5", "window_s = 1e12"),), "slots"),
    "many_uas.toml": (
        (("n_uas = 3", "n_uas = 64"), ("duration_s = 150.0", "duration_s = 40000.0")),
        "GiB",
    ),
}
"""The scenario edits, and the word its error must contain."""


def _costly(tmp_path: Path, name: str) -> Path:
    text = CONTOUR.read_text()
    for old, new in COSTLY[name][0]:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", sorted(COSTLY))
def test_costly_scenario_is_refused_before_allocating(tmp_path: Path, name: str) -> None:
    path = _costly(tmp_path, name)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert str(path) in str(caught.value) and COSTLY[name][1] in str(caught.value)


def test_sim_run_refuses_costly_scenarios_in_bounded_memory(tmp_path: Path) -> None:
    for name in sorted(COSTLY):
        path = _costly(tmp_path, name)
        out = str(tmp_path / "o")
        code, _, err, rss = _run("sim", "run", str(path), "--out", out, cwd=tmp_path)
        assert code == 2, err
        assert err.count("\n") == 1 and err.startswith("radswarm sim run: ") and str(path) in err
        assert rss < PEAK_RSS_LIMIT_KB, (name, rss)
