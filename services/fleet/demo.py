"""`radswarm demo`: the whole fleet on one laptop, as separate processes over the real mesh.

Started, in order, each as its own process: the ground router; the world (autopilot and device
emulators in the scenario's field); the ground station (recorder, mission server, products);
the swarm brain; and per drone a router that dials the ground router through its own link
proxy (so a drone's radio link can be cut, faded and healed), the CZT and CLYC sensor services,
fusion and the agent. Services talk only over Zenoh. A live view follows the mission; at the
end (duration, Ctrl-C or a failure) everything stops in an order that loses nothing — commands
first, then sensors, then the ground station (it fills gaps from the drones' history queryables
and writes the mission products while fusion still serves them), then the rest.

A service that exits meanwhile is restarted as systemd would (`ProcessGroup.supervise`; a
restarted ground station recovers its recording and refills from the drones' history); the
fleet stops as failed only when one is given up (or the world, the emulated hardware, exits).
The closing lines list only the products that exist.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import logging
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import zenoh

from services.fleet.processes import Child, ProcessGroup, pin_listen, radswarm
from services.fleet.secure_demo import BRAIN, GROUND_ROUTER, GROUND_STATION, DemoPki
from services.fleet.view import FleetView
from shared import keys
from shared.geo import Datum
from shared.mesh.codec import ANY_DECODER, DecodeError
from shared.mesh.profiles import client_config
from shared.mesh.proxy import LinkProxy
from shared.mission import write_mission
from shared.radiation_field import Field
from shared.scenario import (
    Scenario,
    build_field,
    load_scenario,
    mission_from_scenario,
)
from shared.swarm.refine_leg import AUTO_REFINER
from shared.world_manifest import WorldManifest, load_manifest

log = logging.getLogger(__name__)

DEFAULT_SCENARIO = "cs137_contour.toml"
SUCCESS_REL_RMSE = 0.08
"""A contour mission succeeds when the centre stayed within 8 % of the contour's equivalent
radius after reaching it (the seed's own indoor result), a seek when it ends within 2 m."""
SUCCESS_SOURCE_ERROR_M = 2.0
SUCCESS_SURVEY_COVERAGE = 0.95
REFINE_GRACE_S = 30.0
"""With a refinement, how long the demo waits past the main mission plus `refine_s` for the
ground's refiner to hand the mission back (it starts counting at the first measurement)."""
"""A survey succeeds when every lane was flown and the true tracks passed ≥ 95 % of the area's
line-spacing cells (`shared/swarm/coverage.py`)."""
INSECURE_WARNING = (
    "radswarm demo: INSECURE (--insecure): plain tcp, no access control, commands and missions "
    "unsigned: any process on this machine can command the fleet"
)


@dataclass(frozen=True)
class DemoOptions:
    scenario: Path | None
    drones: int | None
    duration_s: float | None
    out_dir: Path
    seed: int | None
    fleet: str = "demo"
    live: bool = True
    http: tuple[str, int] | None = None
    """Where the ground station serves the dashboard (host, port 0 = any); None: no dashboard."""
    secure: bool = False
    """Run every link over mutual TLS with access control and sign commands and missions (a
    fresh PKI in the run directory); `radswarm demo` sets it unless `--insecure`."""
    staged: bool = False
    """The ground serves the mission in mode hold until an operator starts it."""
    operators: Path | None = None
    """The dashboard's operators file (else only the one-time login URL logs in)."""


def default_scenario_path() -> Path:
    """The built-in scenario: three drones mapping a Cs-137 contour in about two minutes."""
    return Path(str(resources.files("services.sim") / "scenarios" / DEFAULT_SCENARIO))


@dataclass
class Demo:
    options: DemoOptions
    scenario: Scenario
    scenario_path: Path
    failed: bool = False
    ground_endpoint: str = ""
    pki: DemoPki | None = None
    dashboard_url: str = ""
    login_url: str = ""
    """The dashboard's one-time login URL (an operator session without setup, as Jupyter's)."""

    def __post_init__(self) -> None:
        self.out = self.options.out_dir
        self.run_dir = self.out / "run"
        self.group = ProcessGroup(self.out / "logs")
        self.proxies: dict[str, LinkProxy] = {}
        self.stop = asyncio.Event()
        self.view = FleetView(self.options.fleet)
        self.started_monotonic = 0.0

    @property
    def scheme(self) -> str:
        return "tls" if self.options.secure else "tcp"

    def pki_args(self, kind: str, role: str, ident: str) -> list[str]:
        """`--pki ...` flags for a router (`kind="router"`) or a service; none when not secure."""
        if self.pki is None:
            return []
        if kind == "router":
            return self.pki.router_args(role, ident)
        return self.pki.service_args(role, ident)

    @property
    def duration_s(self) -> float:
        """The main mission's length (a survey's: at most this, it ends with its lanes)."""
        return self.options.duration_s or self.scenario.duration_s

    @property
    def refine_s(self) -> float:
        return self.scenario.mission.refine_s

    @property
    def total_s(self) -> float:
        """How long the demo flies at most: the main mission, then the refinement."""
        if self.refine_s <= 0:
            return self.duration_s
        return self.duration_s + self.refine_s + REFINE_GRACE_S

    async def start_router(
        self, name: str, connect: list[str], pki_args: list[str] | None = None
    ) -> tuple[Child, str]:
        args = ["router", "--listen", f"{self.scheme}/127.0.0.1:0", *(pki_args or [])]
        for endpoint in connect:
            args += ["--connect", endpoint]
        child = self.group.start(name, radswarm(*args))
        record = await child.wait_for_log("router up")
        listen = record.get("listen")
        if not isinstance(listen, list) or not listen:
            raise RuntimeError(f"{name} did not report its endpoint")
        child.argv = pin_listen(child.argv, str(listen[0]))  # a restart keeps the port
        return child, str(listen[0])

    async def wait_for_world(self, world: Child, timeout_s: float = 20.0) -> WorldManifest:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not world.alive():
                raise RuntimeError(f"world exited with {world.exit_code()}: see {world.log_path}")
            if (self.run_dir / "world.json").exists():
                return load_manifest(self.run_dir)
            await asyncio.sleep(0.05)
        raise TimeoutError("the world did not write its manifest")

    async def start(self) -> None:
        fleet, n = self.options.fleet, self.options.drones or self.scenario.swarm.n_uas
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.options.secure:  # the world names its drones uas0..uas{n-1}
            self.pki = DemoPki.create(self.run_dir, fleet, [f"uas{k}" for k in range(n)])
        _, ground_endpoint = await self.start_router(
            "router-ground", [], self.pki_args("router", *GROUND_ROUTER)
        )
        ground_port = int(ground_endpoint.rsplit(":", 1)[1])
        world_args = ["sim", "world", "--scenario", str(self.scenario_path)]
        world_args += ["--run-dir", str(self.run_dir), "--drones", str(n)]
        if self.options.seed is not None:
            world_args += ["--seed", str(self.options.seed)]
        world = self.group.start("world", radswarm(*world_args), restartable=False)
        manifest = await self.wait_for_world(world)
        datum = Datum(manifest.datum_lat_deg, manifest.datum_lon_deg, manifest.datum_alt_m)
        mission = mission_from_scenario(self.scenario, datum, fleet, f"demo-{int(time.time())}")
        mission_path = self.run_dir / "mission.toml"
        write_mission(mission_path, mission)
        ground_args = ["ground", "--fleet", fleet, "--router", ground_endpoint,
                       "--mission", str(mission_path), "--out", str(self.out),
                       "--scenario", str(self.scenario_path),
                       *self.pki_args("service", *GROUND_STATION)]  # fmt: skip
        if self.options.http is not None:
            host, port = self.options.http
            ground_args += ["--http", f"[{host}]:{port}" if ":" in host else f"{host}:{port}"]
            ground_args += ["--one-time-login"]
        if self.options.staged:
            ground_args += ["--staged"]
        if self.options.operators is not None:
            ground_args += ["--operators", str(self.options.operators.resolve())]
        if self.refine_s > 0:
            ground_args += ["--refine-s", str(self.refine_s), "--refine-orbit-cps",
                            str(self.scenario.mission.refine_orbit_cps)]  # fmt: skip
            if self.scenario.mission.mode != "survey":
                ground_args += ["--refine-after-s", str(self.duration_s)]
        ground = self.group.start("ground-station", radswarm(*ground_args))
        brain_args = ["swarm", "--fleet", fleet, "--router", ground_endpoint]
        self.group.start("brain", radswarm(*brain_args, *self.pki_args("service", *BRAIN)))
        for drone in manifest.drones:
            uas = drone.uas_id
            proxy = LinkProxy("127.0.0.1", ground_port)
            await proxy.start()
            self.proxies[uas] = proxy
            if self.pki is not None:
                self.pki.check_drone(uas)
            upstream = proxy.endpoint.replace("tcp/", f"{self.scheme}/", 1)  # TLS through it
            _, endpoint = await self.start_router(
                f"router-{uas}", [upstream], self.pki_args("router", "drone", uas)
            )
            common = ["--uas", uas, "--fleet", fleet, "--router", endpoint]
            common += self.pki_args("service", "drone", uas)
            for kind in ("czt", "clyc"):
                self.group.start(
                    f"{uas}-sensor-{kind}",
                    radswarm("sensor", kind, *common, "--devices", drone.device_dir),
                )
            self.group.start(
                f"{uas}-fusion",
                radswarm(
                    "fusion", *common, "--nav", f"udpin:127.0.0.1:{drone.telemetry_port}",
                    "--store", str(self.run_dir / uas / "fused.sqlite"),
                ),
            )  # fmt: skip
            autopilot = f"udpout:127.0.0.1:{drone.autopilot_port}"
            state_dir = str(self.run_dir / uas)
            self.group.start(
                f"{uas}-agent",
                radswarm(
                    "agent", *common, "--autopilot", autopilot,
                    "--store", str(self.run_dir / uas / "fused.sqlite"), "--state-dir", state_dir,
                ),
            )  # fmt: skip
        if self.options.http is not None:  # the bound URL (port 0 too), from its log line
            record = await ground.wait_for_log("dashboard up", timeout_s=60.0)
            self.dashboard_url = str(record.get("url", ""))
            self.login_url = str(record.get("login_url", ""))
            port = self.dashboard_url.rstrip("/").rsplit(":", 1)[-1]
            if port.isdigit():  # a restarted station serves the same URL
                index = ground.argv.index("--http") + 1
                ground.argv[index] = ground.argv[index].rsplit(":", 1)[0] + f":{port}"
        self.ground_endpoint = ground_endpoint
        self.started_monotonic = time.monotonic()

    async def follow(self) -> None:
        """Feed the live view from the mesh until stopped or the mission's time is up."""
        config = (
            self.pki.view_config(self.ground_endpoint)
            if self.pki is not None
            else client_config(self.ground_endpoint)
        )
        session = await asyncio.to_thread(zenoh.open, config)
        loop = asyncio.get_running_loop()

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                message = ANY_DECODER.decode(sample.payload.to_bytes())
            except DecodeError:
                return
            loop.call_soon_threadsafe(
                self.view.on_message, str(sample.key_expr), message, time.monotonic()
            )

        def on_token(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            loop.call_soon_threadsafe(
                self.view.on_token, str(sample.key_expr), alive, time.monotonic()
            )

        subscriber = session.declare_subscriber(keys.fleet_all(self.options.fleet), on_sample)
        tokens = session.liveliness().declare_subscriber(
            keys.fleet_all(self.options.fleet), on_token, history=True
        )
        try:
            await self.render_until_done()
        finally:
            subscriber.undeclare()
            tokens.undeclare()
            session.close()

    async def render_until_done(self) -> None:
        deadline = self.started_monotonic + self.total_s
        live = self.options.live and sys.stdout.isatty()
        renderer = _RichRenderer(self) if live else None
        last_line = 0.0
        surveyed = refining = False
        with renderer or contextlib.nullcontext():
            while not self.stop.is_set() and time.monotonic() < deadline:
                if self.survey_complete() and not surveyed:
                    surveyed = True
                    print("radswarm demo: survey complete: every lane flown", flush=True)
                    if self.refine_s <= 0:
                        return
                mission = self.view.mission
                if mission is not None and mission.mode == "refine" and not refining:
                    refining = True
                    print("radswarm demo: main mission over: refining the least certain "
                          f"source for {self.refine_s:.0f} s", flush=True)  # fmt: skip
                if self.refinement_over():
                    print("radswarm demo: refinement over", flush=True)
                    return
                supervision = self.group.supervise(time.monotonic())
                for line in supervision.lines:
                    print(f"radswarm demo: {line}", file=sys.stderr, flush=True)
                if supervision.given_up:
                    names = ", ".join(c.name for c in supervision.given_up)
                    print(f"radswarm demo: stopping, given up: {names}", file=sys.stderr)
                    self.failed = True
                    return
                now = time.monotonic()
                if renderer is not None:
                    renderer.update(now)
                elif now - last_line >= 10.0:
                    last_line = now
                    print(
                        f"[{now - self.started_monotonic:5.0f} s] {self.view.summary()}", flush=True
                    )
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.stop.wait(), 0.5)

    async def shutdown(self) -> None:
        """Stop in the order that loses nothing (see the module docstring)."""
        await self.group.shutdown()
        for proxy in self.proxies.values():
            await proxy.stop()

    def refinement_over(self) -> bool:
        """The ground's refiner handed the mission back to the plan's mode."""
        mission = self.view.mission
        return (
            self.refine_s > 0
            and mission is not None
            and mission.issued_by == AUTO_REFINER
            and mission.mode != "refine"
        )

    def survey_complete(self) -> bool:
        """The brain reports every lane of a survey flown."""
        state = self.view.swarm
        return (
            self.scenario.mission.mode == "survey"
            and state is not None
            and state.survey_lanes_total > 0
            and state.survey_lanes_done == state.survey_lanes_total
        )

    def survey_coverage(self) -> float:
        """Fraction of the survey area's cells the drones' true tracks passed (truth.csv)."""
        import numpy as np

        from shared.swarm.coverage import area_coverage

        mi = self.scenario.mission
        assert mi.area_min_m is not None and mi.area_max_m is not None and mi.line_spacing_m
        points = []
        try:
            with (self.run_dir / "truth.csv").open(newline="") as handle:
                rows = csv.reader(handle)
                header = next(rows)
                pairs = [
                    (i, header.index(name[:-4] + "_y_m"))
                    for i, name in enumerate(header)
                    if name.endswith("_x_m")
                ]
                for row in rows:
                    points += [(float(row[i]), float(row[j])) for i, j in pairs]
        except (OSError, StopIteration, ValueError, IndexError) as error:
            log.error("truth.csv unreadable", extra={"fields": {"reason": str(error)}})
            return 0.0
        return area_coverage(np.array(points), mi.area_min_m, mi.area_max_m, mi.line_spacing_m)

    def verdict(self) -> tuple[bool, str]:
        """Did the mission succeed? From the ground station's metrics.json (a survey: from the
        area its true tracks covered, which is added to metrics.json as `survey_coverage`).
        With `refine_s` the main mission must succeed and the ground's refiner must have
        handed the mission back (after its legs, or none when every estimate was settled); the
        planned time goes into metrics.json's `refine` entry as `refine_s`."""
        path = self.out / "metrics.json"
        if not path.exists():
            return False, f"no {path} (see {self.out / 'logs'})"
        ok, why = self._mission_verdict(path)
        if self.refine_s <= 0:
            return ok, why
        metrics = json.loads(path.read_text())
        refine = metrics.get("refine")
        if not isinstance(refine, dict):
            refine = metrics["refine"] = {"t_start_s": None, "seconds": 0.0, "legs": []}
        refine["refine_s"] = self.refine_s
        path.write_text(json.dumps(metrics, indent=2) + "\n")
        legs = refine["legs"]
        if not self.refinement_over():
            return False, f"{why}; the refinement did not end ({len(legs)} leg(s) flown)"
        return ok, f"{why}; refined {len(legs)} leg(s) in {refine['seconds']:.0f} s"

    def _mission_verdict(self, path: Path) -> tuple[bool, str]:
        metrics = json.loads(path.read_text())
        if self.scenario.mission.mode == "survey":
            coverage = self.survey_coverage()
            state = self.view.swarm
            done = state.survey_lanes_done if state is not None else 0
            total = state.survey_lanes_total if state is not None else 0
            metrics.update(
                survey_coverage=coverage, survey_lanes_done=done, survey_lanes_total=total
            )
            path.write_text(json.dumps(metrics, indent=2) + "\n")
            ok = coverage >= SUCCESS_SURVEY_COVERAGE and done == total > 0
            return ok, f"{done}/{total} lanes flown, {coverage * 100:.1f} % of the area's cells"
        if self.scenario.mission.mode == "contour":
            rel = metrics.get("contour_rel_rmse")
            if rel is None:
                return False, "the swarm never reached the contour"
            ok = rel <= SUCCESS_REL_RMSE
            return ok, (
                f"contour reached after {metrics.get('time_to_contour_s'):.0f} s, "
                f"RMS error {metrics.get('contour_rmse_m'):.2f} m = {rel * 100:.1f} % of its radius"
            )
        error = metrics.get("source_error_m")
        if error is None:
            return False, "no source estimate"
        return error <= SUCCESS_SOURCE_ERROR_M, f"final centre {error:.2f} m from the source"


class _RichRenderer:
    """The terminal view (rich), refreshed twice a second."""

    def __init__(self, demo: Demo) -> None:
        from rich.live import Live

        self.demo = demo
        self.live = Live(auto_refresh=False)

    def __enter__(self) -> _RichRenderer:
        self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.live.__exit__(None, None, None)

    def update(self, now: float) -> None:
        from rich.table import Table

        demo = self.demo
        elapsed = now - demo.started_monotonic
        table = Table(
            title=(
                f"radswarm demo — fleet {demo.options.fleet} — {elapsed:.0f}/{demo.total_s:.0f} s"
            ),
            caption=demo.view.summary(),
        )
        columns = ["uas", "mode", "link", "fix", "battery", "position", "sensors", "rates_cps",
                   "neutron_cps", "alarms"]  # fmt: skip
        for column in columns:
            table.add_column(column.replace("_", " "))
        for row in demo.view.rows(now):
            style = "bold red" if row["alarms"] or row["link"] != "up" else None
            table.add_row(*(row[c] for c in columns), style=style)
        self.live.update(table, refresh=True)


async def run_demo(options: DemoOptions) -> int:
    scenario_path = options.scenario or default_scenario_path()
    scenario, base_dir = load_scenario(scenario_path)
    demo = Demo(options, scenario, scenario_path)
    field = build_field(scenario, base_dir)
    if scenario.mission.mode == "contour" and scenario.mission.contour_cps:
        demo.view.contour_error_m = _contour_distance(field, scenario.mission.contour_cps)
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, demo.stop.set)
    if not options.secure:
        print(INSECURE_WARNING, file=sys.stderr, flush=True)
    try:
        await demo.start()
        print(
            f"radswarm demo: {len(demo.proxies)} drones up; logs in {demo.out / 'logs'}",
            flush=True,
        )
        if demo.dashboard_url:
            print(f"radswarm demo: dashboard at {demo.dashboard_url}", flush=True)
            print(
                f"radswarm demo: to command the mission, log in with {demo.login_url}", flush=True
            )
        await demo.follow()
    finally:
        print("radswarm demo: stopping the fleet (the ground station writes the products)…")
        await demo.shutdown()
    ok, why = demo.verdict()
    print(f"radswarm demo: mission {'succeeded' if ok else 'FAILED'}: {why}")
    products = existing_products(demo.out)
    if products:
        print(f"radswarm demo: products in {demo.out}: {', '.join(products)}")
    else:
        log_path = demo.out / "logs" / "ground-station.log"
        print(f"radswarm demo: no mission products were written (see {log_path})")
    return 0 if ok and products and not demo.failed else 1


MAIN_PRODUCTS = ("report.html", "mission.mcap", "track.csv", "measurements.csv", "metrics.json",
                 "contour.geojson", "contour.kml", "map.tif", "map.png", "plot.png")  # fmt: skip
"""The products the closing line names first, in this order (docs/fleet.md has them all)."""


def existing_products(out: Path) -> list[str]:
    """The products the ground station listed in `products.json` that exist now: the main
    ones in `MAIN_PRODUCTS` order, then a count of the rest (N42 spectra, earlier recordings)."""
    try:
        listed = json.loads((out / "products.json").read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(listed, list):
        return []
    present = {
        name for name in listed
        if isinstance(name, str) and not name.startswith(("logs/", "run/"))
        and (out / name).is_file()
    }  # fmt: skip
    main = [name for name in MAIN_PRODUCTS if name in present]
    rest = len(present) - len(main) - (1 if "products.json" in present else 0)
    return [*main, f"{rest} more"] if rest > 0 else main


def _contour_distance(field: Field, level_cps: float) -> Callable[[float, float], float]:
    """Distance (m) from a point to the true contour (at t = 0), from a grid evaluated once."""
    import numpy as np

    from shared.mapping.contours import contour_lines, distance_to_polylines, evaluation_grid

    sources = field.source_positions(0.0)
    centre = sources.mean(axis=0) if sources.size else np.zeros(2)
    x, y = evaluation_grid(centre[None, :], field, 200.0, 400)
    gx, gy = np.meshgrid(x, y)
    lines = contour_lines(x, y, field.rate_cps(gx, gy, 0.0), level_cps)

    def distance(east_m: float, north_m: float) -> float:
        return float(distance_to_polylines(np.array([[east_m, north_m]]), lines)[0])

    return distance
