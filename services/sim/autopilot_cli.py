"""`radswarm sim autopilot`: run one ArduPilot-Copter emulator (and optionally its RTK receiver).

    radswarm sim autopilot --sysid 2 --out 127.0.0.1:14552 --out 127.0.0.1:14562 \\
        --home 47.3977,8.5456,488 --bind 127.0.0.1:5762 --sbp 127.0.0.1:55555

Telemetry goes to every --out (UDP, the companion's `udpin:` ports) and to any peer that sends
us MAVLink (a client on `udpout:` to --bind). Prints one JSON line with the bound addresses once
it runs; stops on SIGINT/SIGTERM or after --duration seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys


def _host_port(text: str, what: str) -> tuple[str, int]:
    s = text.removeprefix("udpout:").removeprefix("udp:").removeprefix("udpin:")
    host, sep, port = s.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: expected HOST:PORT")
    return host, int(port)


def _out(text: str) -> tuple[str, int]:
    return _host_port(text, "--out")


def _bind(text: str) -> tuple[str, int]:
    return _host_port(text, "--bind")


def _sbp(text: str) -> tuple[str, int]:
    return _host_port(text, "--sbp")


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home {text!r}: expected LAT,LON,ALT") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -1000 <= alt <= 100_000):
        raise argparse.ArgumentTypeError(f"--home {text!r}: out of range")
    return lat, lon, alt


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `sim autopilot`."""
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id (1..255)")
    parser.add_argument(
        "--out",
        type=_out,
        action="append",
        default=[],
        metavar="HOST:PORT",
        help="send telemetry to this UDP endpoint (repeatable)",
    )
    parser.add_argument(
        "--home",
        type=_home,
        default=(47.3977, 8.5456, 488.0),
        metavar="LAT,LON,ALT",
        help="home / EKF origin, WGS-84 degrees and ellipsoidal height (m)",
    )
    parser.add_argument(
        "--bind",
        type=_bind,
        default=("127.0.0.1", 0),
        metavar="HOST:PORT",
        help="local UDP address for commands (default 127.0.0.1, any free port)",
    )
    parser.add_argument(
        "--sbp",
        type=_sbp,
        default=None,
        metavar="HOST:PORT",
        help="also serve an emulated Swift RTK receiver (SBP over TCP) on the same antenna",
    )
    parser.add_argument("--seed", type=int, default=0, help="GPS noise seed")
    parser.add_argument("--rate-hz", type=float, default=20.0, help="telemetry rate")
    parser.add_argument(
        "--geoid-undulation-m",
        type=float,
        default=0.0,
        help="ellipsoid − MSL height at home (GPS_RAW_INT.alt is MSL)",
    )
    parser.add_argument("--duration", type=float, default=0.0, help="stop after N s (0 = run)")


async def _run(args: argparse.Namespace) -> int:
    from services.sim.autopilot import AutopilotEmulator
    from services.sim.sbp_receiver import SbpReceiverEmulator

    emu = AutopilotEmulator(
        args.sysid,
        args.home,
        outs=args.out,
        bind=args.bind,
        seed=args.seed,
        rate_hz=args.rate_hz,
        geoid_undulation_m=args.geoid_undulation_m,
    )
    await emu.start()
    rx = None
    host, port = emu.local_address[:2]
    info: dict[str, object] = {"sysid": args.sysid, "mavlink": f"udpout:{host}:{port}"}
    try:
        if args.sbp is not None:

            def truth():
                n, e, d = emu.vel_ned
                return emu.true_position_geodetic(), (float(n), float(e), float(d))

            rx = SbpReceiverEmulator(truth, args.home, host=args.sbp[0], port=args.sbp[1])
            await rx.start()
            info["sbp"] = f"sbp+tcp:{args.sbp[0]}:{rx.port}"
        print(json.dumps(info), flush=True)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        timeout = args.duration if args.duration > 0 else None
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), timeout)
    finally:
        if rx is not None:
            await rx.stop()
        await emu.stop()
    return 0


def main(args: argparse.Namespace) -> int:
    """Run the emulator; exit code 0 on a clean stop, 2 on bad arguments or a busy port."""
    if not 1 <= args.sysid <= 255:
        print(f"sim autopilot: --sysid {args.sysid} must be 1..255", file=sys.stderr)
        return 2
    if not 0 < args.rate_hz <= 400:
        print(f"sim autopilot: --rate-hz {args.rate_hz} must be in (0, 400]", file=sys.stderr)
        return 2
    from shared.mesh.runtime import run_event_loop

    try:
        return run_event_loop(_run(args))
    except OSError as exc:
        print(f"sim autopilot: cannot open a socket: {exc}", file=sys.stderr)
        return 2
