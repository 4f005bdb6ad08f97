"""`radswarm psd generate` and `radswarm psd analyze` end to end (in-process)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli import main
from tests.clyc_helpers import as_bytes, buffer_words, capture


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_generate_then_analyze_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cap = tmp_path / "c.bin"
    rc, out, _ = _run(
        capsys,
        "psd",
        "generate",
        str(cap),
        "--gamma-cps",
        "20000",
        "--neutron-cps",
        "1000",
        "--duration-s",
        "3",
        "--seed",
        "1",
        "--json",
    )
    assert rc == 0
    truth = json.loads(out)
    assert cap.stat().st_size == truth["buffers"] * 2048
    rc, out, _ = _run(capsys, "psd", "analyze", str(cap), "--json")
    assert rc == 0
    res = json.loads(out)
    for key in (
        "events",
        "gammas",
        "neutrons",
        "fom",
        "fom_unc",
        "psd_boundary",
        "neutron_peak_keVee",
        "duration_s",
        "errors",
    ):
        assert key in res
    assert res["events"] == truth["events"]
    assert res["gammas"] + res["neutrons"] == res["events"]
    assert res["neutrons"] == pytest.approx(truth["neutrons"], rel=0.01)
    assert res["fom"] == pytest.approx(2.3, rel=0.05)
    assert res["neutron_peak_keVee"] == pytest.approx(3200.0)
    assert res["kev_per_bin"] == pytest.approx(1.25, rel=0.01)
    assert res["duration_s"] == pytest.approx(3.0, rel=0.01)
    assert res["errors"] == 0


def test_analyze_readable_summary_and_given_gain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, _ = capture()
    cap = tmp_path / "c.bin"
    cap.write_bytes(data)
    rc, out, _ = _run(capsys, "psd", "analyze", str(cap), "--kev-per-bin", "1.25")
    assert rc == 0
    assert "FOM" in out and "neutrons" in out and "(given)" in out


def test_corrupt_buffers_and_partial_tail_are_counted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, truth = capture()
    bad = as_bytes(buffer_words([(100, 10, 1)], tail=999))
    cap = tmp_path / "c.bin"
    cap.write_bytes(data[: 2048 * 10] + bad + data[2048 * 10 :] + data[:700])
    rc, out, _ = _run(capsys, "psd", "analyze", str(cap), "--json")
    assert rc == 0
    res = json.loads(out)
    assert res["events"] == truth["events"] if isinstance(truth, dict) else truth.events
    assert res["error_counts"]["bad_count_buffers"] == 1
    assert res["error_counts"]["truncated_buffers"] == 1
    assert res["errors"] == 2


@pytest.mark.parametrize("content", [b"", b"\x01" * 1000, b"\x00" * 4096, bytes(range(256)) * 64])
def test_not_a_capture_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    f = tmp_path / "x.bin"
    f.write_bytes(content)
    rc, out, err = _run(capsys, "psd", "analyze", str(f))
    assert rc == 2
    assert str(f) in err and out == ""


def test_missing_file_and_directory_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for path in (tmp_path / "missing.bin", tmp_path):
        rc, _, err = _run(capsys, "psd", "analyze", str(path))
        assert rc == 2
        assert "cannot read" in err or "not a regular file" in err


def test_bad_arguments_exit_2(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["psd", "analyze", str(tmp_path / "x"), "--kev-per-bin", "-3"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["psd", "generate", str(tmp_path / "x"), "--fom", "nan"])
    assert exc.value.code == 2


def test_record_from_emulated_device(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from services.sim.emulators.emorpho import EmulatedEmorpho, PtyEmorpho

    out = tmp_path / "rec.bin"
    with PtyEmorpho(EmulatedEmorpho(serial="EMU-REC", seed=5)) as emu:
        emu.set_rates(20000.0, 1000.0)
        rc, text, _ = _run(capsys, "psd", "record", emu.path, str(out), "--duration-s", "0.5")
    assert rc == 0 and "EMU-REC" in text
    size = out.stat().st_size
    assert size > 0 and size % 2048 == 0
    rc, text, _ = _run(capsys, "psd", "analyze", str(out), "--json")
    assert rc == 0 and json.loads(text)["errors"] == 0


def test_record_unopenable_port_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(capsys, "psd", "record", str(tmp_path / "no-tty"), str(tmp_path / "o"))
    assert rc == 2 and "cannot open" in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--spectrum-period-s", "0.05"], "at least the count window"),
        (["--peaks-window-s", "1"], "at least the spectrum period"),
        (["--roi", "a:100", "--roi", "a:200"], "unique"),
        (["--record", "."], "--record"),
    ],
)
def test_sensor_clyc_rejects_bad_flag_combinations(
    capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    try:
        rc = main(["sensor", "clyc", "--uas", "u1", *extra])
    except SystemExit as exit_:  # a bad value: argparse's exit, naming the flag
        rc = exit_.code
    err = capsys.readouterr().err
    assert rc == 2 and message in err and f"{extra[0]} " in err


@pytest.mark.parametrize(
    "bad", [["--window-s", "0"], ["--kev-per-bin", "-1"], ["--roi", "cs137"], ["--roi", "x/y:1"]]
)
def test_sensor_clyc_flag_types(capsys: pytest.CaptureFixture[str], bad: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sensor", "clyc", "--uas", "u1", *bad])
    assert exc.value.code == 2
    assert "error: argument" in capsys.readouterr().err
