"""`radswarm sim`: the fast in-process simulator (`sim run SCENARIO.toml --out DIR`).

Sub-verbs live in one sub-subparser; each is a `_register_<name>(subparsers)` function here,
so `sim world` and `sim autopilot` are one function each.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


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


def _register_world(sub: argparse._SubParsersAction) -> None:
    _register_lazy(
        sub,
        "world",
        "the laptop fleet's emulated drones, devices and radiation field",
        "services.sim.world_cli",
    )


def _register_autopilot(sub: argparse._SubParsersAction) -> None:
    _register_lazy(
        sub,
        "autopilot",
        "an ArduPilot-Copter MAVLink 2 emulator over UDP",
        "services.sim.autopilot_cli",
    )


def _register_lazy(sub: argparse._SubParsersAction, name: str, help_text: str, module: str) -> None:
    """A sub-verb whose options are built only when it runs.

    Why: building `sim world`'s options imports the whole emulated fleet (~1 s); doing that for
    every `radswarm` invocation would cost `sim run` its start-up budget. The stub takes the
    remaining words verbatim (`prefix_chars` that no option uses) and the handler parses them
    with the module's own `add_arguments`, so `--help`, errors and defaults are unchanged.
    """
    p = sub.add_parser(name, help=help_text, add_help=False, prefix_chars="\x00")
    p.add_argument("words", nargs=argparse.REMAINDER)

    def handler(args: argparse.Namespace) -> int:
        import importlib

        mod = importlib.import_module(module)
        full = argparse.ArgumentParser(prog=f"radswarm sim {name}", description=mod.__doc__)
        mod.add_arguments(full)
        return int(mod.main(full.parse_args(args.words)) or 0)

    p.set_defaults(handler=handler)


def _register_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario file; write track.csv, metrics.json and plot.png",
        description=(
            "Run SCENARIO.toml in-process (field, sensors, the swarm controller, vehicle "
            "dynamics) and write track.csv, metrics.json and plot.png into --out. "
            "Example scenarios ship in services/sim/scenarios/ (e.g. cs137_contour.toml); "
            "a bare name is looked up there."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file, or the name of a shipped scenario")
    p.add_argument("--out", required=True, type=Path, help="output directory (created)")
    p.add_argument("--no-plot", action="store_true", help="skip plot.png")
    p.set_defaults(handler=_run)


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
    from services.sim.runner import run
    from shared.mission_outputs import compute_metrics, write_metrics, write_plot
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
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"radswarm sim run: cannot create {args.out}: {exc}", file=sys.stderr)
        return 2
    result = run(scenario, field, config)
    metrics = compute_metrics(scenario, field, result, result.decisions, result.wall_s)
    write_track(args.out / "track.csv", result)
    write_metrics(args.out / "metrics.json", metrics)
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
    print(
        " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items())
    )
    return 0
