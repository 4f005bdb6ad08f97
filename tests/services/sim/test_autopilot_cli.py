"""`sim autopilot` handler: argument checks and a short real run in a subprocess."""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.sim import autopilot_cli


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    autopilot_cli.add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.parametrize(
    "argv", [["--out", "nohost"], ["--home", "1,2"], ["--home", "95,0,0"], ["--bind", "h:99999"]]
)
def test_bad_arguments_are_rejected(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        parse(argv)
    assert exc.value.code == 2
    assert argv[0] in capsys.readouterr().err


def test_bad_sysid_and_rate(capsys) -> None:
    assert autopilot_cli.main(parse(["--sysid", "300"])) == 2
    assert autopilot_cli.main(parse(["--rate-hz", "0"])) == 2
    assert "--sysid 300" in capsys.readouterr().err


_RUN = (
    "import argparse, sys; from services.sim import autopilot_cli as c; "
    "p = argparse.ArgumentParser(); c.add_arguments(p); "
    "raise SystemExit(c.main(p.parse_args(sys.argv[1:])))"
)


def test_runs_and_streams_to_every_out() -> None:
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(5.0)
        socks.append(s)
    outs = [a for s in socks for a in ("--out", f"127.0.0.1:{s.getsockname()[1]}")]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _RUN,
            "--sysid",
            "7",
            "--duration",
            "1.5",
            "--sbp",
            "127.0.0.1:0",
            *outs,
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        info = json.loads(proc.stdout.readline())
        assert info["sysid"] == 7 and info["mavlink"].startswith("udpout:127.0.0.1:")
        assert info["sbp"].startswith("sbp+tcp:127.0.0.1:")
        for s in socks:
            mav = mav2.MAVLink(None)
            kinds = set()
            while "GPS_RAW_INT" not in kinds:
                data, _ = s.recvfrom(4096)
                for m in mav.parse_buffer(data) or []:
                    assert m.get_srcSystem() == 7
                    kinds.add(m.get_type())
        assert proc.wait(10) == 0
    finally:
        proc.kill()
        for s in socks:
            s.close()
