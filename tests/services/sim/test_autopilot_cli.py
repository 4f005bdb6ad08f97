"""`radswarm sim autopilot`: argument checks and a short real run in a subprocess."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.cli import main


@pytest.mark.parametrize(
    "argv",
    [
        ["--out", "nohost"], ["--home", "1,2"], ["--home", "95,0,0"], ["--bind", "h:99999"],
        ["--sysid", "300"], ["--rate-hz", "0"], ["--duration", "-1"],
    ],
)  # fmt: skip
def test_bad_arguments_are_rejected_naming_the_flag(argv, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "autopilot", *argv])
    assert exc.value.code == 2
    assert f"argument {argv[0]}:" in capsys.readouterr().err


_RUN = "import sys; from services.cli import main; raise SystemExit(main(sys.argv[1:]))"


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
            "sim",
            "autopilot",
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
