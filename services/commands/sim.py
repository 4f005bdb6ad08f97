"""`radswarm sim`: the fast in-process simulator (`sim run SCENARIO.toml --out DIR`).

Sub-verbs live in one sub-subparser; each is a `_register_<name>(subparsers)` function here.
`sim world` and `sim autopilot` define their flags here and validate them into the
simulator's `WorldConfig` / `AutopilotConfig` (services/sim/config.py); the simulator is
imported only when one runs, so `sim run` starts fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_log_level_argument, geodetic


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sim",
        help="simulate missions (fast in-process simulator)",
        description=(
            "Simulation tools: `run` runs a scenario with the real controller, no mesh; "
            "`world` emulates the fleet's drones and devices for the mesh; `autopilot` runs "
            "one MAVLink autopilot emulator."
        ),
    )
    sub = parser.add_subparsers(dest="sim_verb", metavar="SUBVERB")
    sub.required = True
    _register_run(sub)
    _register_world(sub)
    _register_autopilot(sub)


def _host_port(text: str) -> tuple[str, int]:
    """argparse type for `HOST:PORT` (a `udpout:`/`udp:`/`udpin:` prefix is dropped), split
    into host and port; the config checks the port's range."""
    s = text.removeprefix("udpout:").removeprefix("udp:").removeprefix("udpin:")
    host, sep, port = s.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT")
    return host, int(port)


def add_autopilot_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm sim autopilot`."""
    parser.add_argument("--sysid", type=int, help="MAVLink system id (1..255, default 1)")
    parser.add_argument(
        "--out", type=_host_port, action="append", metavar="HOST:PORT",
        help="send telemetry to this UDP endpoint (repeatable)",
    )  # fmt: skip
    parser.add_argument(
        "--home", type=geodetic, metavar="LAT,LON,ALT",
        help="home / EKF origin, WGS-84 degrees and ellipsoidal height (m) "
        "(default 47.3977,8.5456,488)",
    )  # fmt: skip
    parser.add_argument(
        "--bind", type=_host_port, metavar="HOST:PORT",
        help="local UDP address for commands (default 127.0.0.1, any free port)",
    )  # fmt: skip
    parser.add_argument(
        "--sbp", type=_host_port, metavar="HOST:PORT",
        help="also serve an emulated Swift RTK receiver (SBP over TCP) on the same antenna",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, help="GPS noise seed (default 0)")
    parser.add_argument("--rate-hz", type=float, help="telemetry rate (default 20)")
    parser.add_argument(
        "--geoid-undulation-m", type=float,
        help="ellipsoid − MSL height at home (GPS_RAW_INT.alt is MSL; default 0)",
    )  # fmt: skip
    parser.add_argument("--duration", type=float, help="stop after N s (default 0: run)")


def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm sim world`."""
    parser.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML")
    parser.add_argument("--run-dir", required=True, metavar="DIR", help="manifest, devices, truth")
    parser.add_argument("--drones", type=int, metavar="N", help="default: the scenario's n_uas")
    parser.add_argument(
        "--datum", type=geodetic, metavar="LAT,LON,ALT",
        help="fleet datum (local ENU origin), WGS-84 degrees and ellipsoidal metres "
        "(default 36,-115,700)",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, metavar="K", help="default: the scenario's seed")
    add_log_level_argument(parser)


def _autopilot_config() -> type:
    from services.sim.config import AutopilotConfig

    return AutopilotConfig


def _run_autopilot(config: Any) -> int:
    from services.sim.autopilot_cli import run

    return run(config)


def _world_config() -> type:
    from services.sim.config import WorldConfig

    return WorldConfig


def _run_world(config: Any) -> int:
    from services.sim.world_cli import run

    return run(config)


AUTOPILOT = Entry(add_autopilot_arguments, _autopilot_config, _run_autopilot)
WORLD = Entry(add_world_arguments, _world_config, _run_world)


def _register_world(sub: argparse._SubParsersAction) -> None:
    help_text = "the laptop fleet's emulated drones, devices and radiation field"
    p = sub.add_parser("world", help=help_text, description=help_text)
    WORLD.add_arguments(p)
    p.set_defaults(handler=WORLD.handler(p))


def _register_autopilot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "autopilot",
        help="an ArduPilot-Copter MAVLink 2 emulator over UDP",
        description=(
            "Run one ArduPilot-Copter emulator: telemetry to every --out (UDP) and to any peer "
            "that sends it MAVLink on --bind; prints one JSON line with the bound addresses "
            "once it runs; stops on SIGINT/SIGTERM or after --duration seconds."
        ),
    )
    AUTOPILOT.add_arguments(p)
    p.set_defaults(handler=AUTOPILOT.handler(p))


def _register_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario file; write track.csv, metrics.json, sources and plot.png",
        description=(
            "Run SCENARIO.toml in-process (field, sensors, the swarm controller, vehicle "
            "dynamics) and write track.csv, metrics.json, sources.geojson, sources.kml "
            "(the estimated sources with their 95 %% ellipses, WGS-84 at --datum) and plot.png "
            "into --out. "
            "Example scenarios ship in services/sim/scenarios/ (e.g. cs137_contour.toml); "
            "a bare name is looked up there."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file, or the name of a shipped scenario")
    p.add_argument("--out", required=True, type=Path, help="output directory (created)")
    p.add_argument("--no-plot", action="store_true", help="skip plot.png")
    p.add_argument(
        "--datum", type=geodetic, metavar="LAT,LON,ALT",
        help="local ENU origin of the products, WGS-84 degrees and ellipsoidal metres "
        "(default 36,-115,700, the emulated fleet's)",
    )  # fmt: skip
    p.set_defaults(handler=_run)


def _write_sources(out: Path, origin: Any, entries: list[Any], name: str) -> None:
    """sources.geojson and sources.kml, the same writers as the ground station's products."""
    import json

    from services.ground_station.source_products import sources_geojson, sources_kml

    doc = sources_geojson(origin, entries, f"sim-{name}")
    (out / "sources.geojson").write_text(json.dumps(doc) + "\n", encoding="utf-8")
    (out / "sources.kml").write_bytes(sources_kml(origin, entries, f"radswarm sim {name}"))


def _resolve(name: str) -> Path:
    path = Path(name)
    if path.exists():
        return path
    shipped = Path(__file__).resolve().parent.parent / "sim" / "scenarios"
    for candidate in (shipped / name, shipped / f"{name}.toml"):
        if candidate.exists():
            return candidate
    return path


def _run(args: argparse.Namespace) -> int:
    from services.sim.localize import sim_metrics
    from services.sim.runner import run
    from services.sim.world import DEFAULT_DATUM
    from shared.geo import Datum
    from shared.mission_outputs import write_metrics, write_plot
    from shared.scenario import ScenarioError, build_field, controller_config, load_scenario
    from shared.tracks import write_track

    path = _resolve(args.scenario)
    try:
        scenario, base = load_scenario(path)
        field = build_field(scenario, base)
        config = controller_config(scenario, where=str(path))
    except ScenarioError as exc:
        print(f"radswarm sim run: {exc}", file=sys.stderr)
        return 2
    try:
        origin = Datum(*(args.datum or DEFAULT_DATUM))
    except ValueError as exc:
        print(f"radswarm sim run: --datum: {exc}", file=sys.stderr)
        return 2
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"radswarm sim run: cannot create {args.out}: {exc}", file=sys.stderr)
        return 2
    try:
        result = run(scenario, field, config)
        metrics = sim_metrics(scenario, field, result)
    except MemoryError:  # the cost check's estimate is below the limit, yet it did not fit
        print(f"radswarm sim run: {path}: out of memory running the scenario", file=sys.stderr)
        return 2
    write_track(args.out / "track.csv", result)
    write_metrics(args.out / "metrics.json", metrics)
    _write_sources(args.out, origin, metrics["sources_estimated"], path.stem)
    if not args.no_plot:
        write_plot(args.out / "plot.png", scenario, field, result, title=path.name)
    summary = {
        k: metrics.get(k)
        for k in (
            "time_to_contour_s",
            "contour_rmse_m",
            "contour_rel_rmse",
            "source_error_m",
            "path_length_m_mean",
            "realtime_factor",
        )
    }
    if "refine" in metrics:
        summary["refine_legs"] = len(metrics["refine"]["legs"])
    print(
        " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items())
    )
    return 0
