"""The simulated world of the laptop fleet: autopilots, devices and the radiation field.

One process holds, per drone, an ArduPilot-like autopilot emulator (MAVLink 2 over UDP), an
emulated GR1 (HID reports on a seqpacket socket) and an emulated eMorpho (a pty), and drives
the devices from the scenario's field at each drone's *true* position. The services see only
the byte-level interfaces and the device descriptors, exactly as on a real drone, so nothing
downstream knows it is simulated.

The world writes `world.json` (the manifest: per drone its UDP ports and device directory) for
the orchestrator, and `truth.csv` (true positions and field rates at 10 Hz) for the mission
metrics. Scenario `[[plug_events]]` unplug and replug sensors at given times.

Faults at run time (the chaos tests): the world polls `run_dir/faults.json`, written
atomically by whoever injects them, e.g. `{"uas1": {"gps": "lost", "czt": "unplugged"}}`:
per drone `gps` (`rtk_fixed`, `rtk_float`, `3d`, `lost`: the autopilot emulator's `set_gps`),
`czt` and `clyc` (`plugged`, `unplugged`). A bad file is logged and ignored.
"""

from __future__ import annotations

import asyncio
import csv
import logging
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import msgspec
import numpy as np

from services.sim.autopilot import AutopilotEmulator, BatteryModel
from services.sim.emulators.emorpho.device import EmulatedEmorpho
from services.sim.emulators.emorpho.model import ClycModel
from services.sim.emulators.emorpho.pty_device import PtyEmorpho
from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import Background, GammaLine
from services.sim.runner import start_positions
from services.sim.scene import SceneLines, rates_by_nuclide, scene_lines
from shared.device_events import DeviceDescriptor, remove_descriptor, write_descriptor
from shared.devices.emorpho.protocol import USB_PID, USB_VID
from shared.geo import Datum
from shared.radiation_field import Field, PointSource
from shared.scenario import PlugEventSpec, Scenario
from shared.world_manifest import DroneManifest, WorldManifest

log = logging.getLogger(__name__)

TICK_S = 0.1
CLYC_SCENE = ClycModel(lines=((661.657, 0.9), (1460.82, 0.1)))
"""A CLYC scene of Cs-137 and the ground's K-40 (the benches'); the world builds its own from
the scenario's nuclides (`services/sim/scene.py`)."""
GR1_TICK_S = 0.02
"""The emulated GR1s' report tick in the world (the emulator's own default is 5 ms).

Why 20 ms: every tick costs a thread wake-up and a Poisson draw whatever the rate; at field
rates most 5 ms ticks carry no event at all. 20 ms (50 reports/s at most per device batch)
is still far finer than the services' 100 ms count batches."""
CLYC_STEP_NS = 50_000_000
"""The emulated eMorphos generate events in steps of at least 50 ms (`min_advance_ns`)."""
CLYC_POLL_S = 0.05
DEFAULT_DATUM = (36.0, -115.0, 700.0)
"""An arbitrary desert datum (lat, lon, ellipsoidal height) for the emulated fleet."""


def free_udp_port() -> int:
    """A UDP port free on loopback now (bound and released: fine for a local fleet)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def neutron_field(scenario: Scenario) -> Field:
    """The thermal-neutron field for the CLYCs (background only when the scenario has none)."""
    spec = scenario.neutron
    if spec is None:
        return Field(background_cps=0.0)
    return Field(
        sources=tuple(PointSource(s.position_m, s.strength_cps_at_1m) for s in spec.sources),
        background_cps=spec.background_cps,
        air_mu_per_m=spec.air_mu_per_m,
    )


@dataclass
class ClycUnit:
    """An emulated eMorpho with its hot-plug descriptor (a new pty at every plug)."""

    serial: str
    device_dir: Path
    seed: int
    model: ClycModel = CLYC_SCENE
    pty: PtyEmorpho | None = None
    rates: tuple[float, float] = (0.0, 0.0)
    line_weights: tuple[float, ...] | None = None

    @property
    def descriptor_name(self) -> str:
        return f"clyc-{self.serial}"

    @property
    def plugged(self) -> bool:
        return self.pty is not None

    def plug(self) -> None:
        if self.pty is not None:
            return
        device = EmulatedEmorpho(
            self.model, serial=self.serial, seed=self.seed, min_advance_ns=CLYC_STEP_NS
        )
        self.pty = PtyEmorpho(device, poll_s=CLYC_POLL_S)
        self.pty.set_rates(*self.rates, self.line_weights)
        self.pty.start()
        write_descriptor(
            self.device_dir,
            self.descriptor_name,
            DeviceDescriptor(
                devnode=self.pty.path,
                subsystem="tty",
                vendor_id=USB_VID,
                product_id=USB_PID,
                serial=self.serial,
                model="eMorpho CLYC",
            ),
        )

    def unplug(self) -> None:
        if self.pty is None:
            return
        remove_descriptor(self.device_dir, self.descriptor_name)
        self.pty.vanish()
        self.pty = None

    def set_rates(
        self, gamma_cps: float, neutron_cps: float, line_weights: tuple[float, ...] | None = None
    ) -> None:
        self.rates = (gamma_cps, neutron_cps)
        self.line_weights = line_weights
        if self.pty is not None:
            self.pty.set_rates(gamma_cps, neutron_cps, line_weights)


class DroneFaults(msgspec.Struct, forbid_unknown_fields=True):
    """Injected faults of one drone (`faults.json`); None leaves that part as it is."""

    gps: Literal["rtk_fixed", "rtk_float", "3d", "lost"] | None = None
    czt: Literal["plugged", "unplugged"] | None = None
    clyc: Literal["plugged", "unplugged"] | None = None


FAULTS_FILE = "faults.json"


@dataclass
class WorldDrone:
    index: int
    uas_id: str
    autopilot: AutopilotEmulator
    czt: EmulatedGR1
    clyc: ClycUnit
    manifest: DroneManifest
    _counted: tuple[int, float, float] | None = None
    """(LLD channel, source fraction, background fraction) of `counted_fractions`."""
    _per_decay: tuple[int, np.ndarray] | None = None
    """(LLD channel, counted CZT counts per decay of each scene nuclide) of `counted_per_decay`."""

    def counted_fractions(self) -> tuple[float, float]:
        """Fractions of the emulated GR1's source and background counts that land above its
        LLD, i.e. that it reports (computed again when the driver sets another LLD).

        The scenario's field is in *counted* counts/s — `radswarm sim run` counts exactly
        `Field.rate_cps` — while the GR1 model is set in detected counts before the LLD. Without
        this the gross rate came out ~4 % low and the mesh fleet flew its contour ~0.35 m inside
        the true one (the bulk of its error over `sim run`'s).
        """
        lld = self.czt.device.lld_channel
        if self._counted is None or self._counted[0] != lld:
            fractions = []
            for source_cps, continuum_cps in ((1000.0, 0.0), (0.0, 1000.0)):
                self.czt.set_rates(
                    source_cps=source_cps,
                    background=Background(continuum_cps=continuum_cps, k40_incident_cps=0.0),
                )
                expected = self.czt.device.expected_cps
                fractions.append(float(expected[lld:].sum() / expected.sum()))
            self._counted = (lld, fractions[0], fractions[1])
        return self._counted[1], self._counted[2]

    def counted_per_decay(self, scene: SceneLines) -> np.ndarray:
        """Counts the GR1 reports (above its LLD) per unit incident decay rate of each of the
        scene's nuclides: the scale from the field's counted rate to incident photons."""
        lld = self.czt.device.lld_channel
        if self._per_decay is None or self._per_decay[0] != lld:
            per = []
            for row in scene.intensity:
                lines = zip(scene.energies_keV, row, strict=True)
                self.czt.set_rates([GammaLine(e, float(i)) for e, i in lines], background=None)
                per.append(float(self.czt.device.expected_cps[lld:].sum()))
            self._per_decay = (lld, np.array(per))
        return self._per_decay[1]

    def set_czt_scene(
        self, scene: SceneLines, counted_cps: np.ndarray, background_cps: float
    ) -> np.ndarray:
        """Make the GR1 count `counted_cps` per scene nuclide (the field's rates at the drone,
        background excluded) over `background_cps` of continuum; returns the decay rates."""
        decays = np.asarray(counted_cps, dtype=float) / self.counted_per_decay(scene)
        incident = scene.incident_per_decay(decays)
        _, background_fraction = self.counted_fractions()
        self.czt.set_rates(
            [GammaLine(e, float(r)) for e, r in zip(scene.energies_keV, incident, strict=True)],
            background=Background(
                continuum_cps=background_cps / background_fraction, k40_incident_cps=0.0
            ),
        )
        return decays

    def set_czt_counted(self, total_cps: float, background_cps: float) -> None:
        """Make the GR1 report `total_cps` (field rate incl. `background_cps`) on average."""
        source_fraction, background_fraction = self.counted_fractions()
        self.czt.set_rates(
            source_cps=max(total_cps - background_cps, 0.0) / source_fraction,
            background=Background(
                continuum_cps=background_cps / background_fraction, k40_incident_cps=0.0
            ),
        )


@dataclass
class World:
    """N drones in one radiation field; `run()` until stopped."""

    scenario: Scenario
    gamma_field: Field
    run_dir: Path
    n_drones: int
    datum: Datum = field(default_factory=lambda: Datum(*DEFAULT_DATUM))
    seed: int = 0
    drones: list[WorldDrone] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.neutrons = neutron_field(self.scenario)
        self.source_nuclides = [s.nuclide for s in self.gamma_field.sources]
        grid_nuclide = ["Cs137"] if self.gamma_field.grid is not None else []  # as before
        self.scene = scene_lines(self.source_nuclides + grid_nuclide or ["Cs137"])
        self.clyc_model = ClycModel(lines=self.scene.clyc_lines())
        self._pending_events: list[PlugEventSpec] = sorted(
            self.scenario.plug_events, key=lambda e: e.t_s
        )
        self._faults_mtime: int | None = None
        bad = [e for e in self._pending_events if e.uas >= self.n_drones]
        if bad:
            raise ValueError(f"plug event for UAS index {bad[0].uas}: only {self.n_drones} drones")
        extra = [u.index for u in self.scenario.swarm.uas if u.index >= self.n_drones]
        if extra:
            raise ValueError(f"[[swarm.uas]] index {extra[0]}: only {self.n_drones} drones")

    def build(self) -> None:
        """Create the drones (emulators not yet started) and write the manifest."""
        sw = self.scenario.swarm
        starts = start_positions(self.n_drones, sw.start_center_m, sw.radius_m)
        for k, (east, north) in enumerate(starts.tolist()):
            uas_id = f"uas{k}"
            device_dir = self.run_dir / uas_id / "devices"
            device_dir.mkdir(parents=True, exist_ok=True)
            lat, lon, alt = (float(v) for v in self.datum.from_enu([east, north, 0.0]))
            telemetry_port, autopilot_port = free_udp_port(), free_udp_port()
            spec = sw.uas_spec(k)
            battery = BatteryModel(
                capacity_wh=(spec.battery_capacity_wh if spec else None) or sw.battery_capacity_wh,
                initial_fraction=spec.battery_fraction if spec else 1.0,
            )
            autopilot = AutopilotEmulator(
                sysid=k + 1,
                home=(lat, lon, alt),
                outs=[("127.0.0.1", telemetry_port)],
                bind=("127.0.0.1", autopilot_port),
                seed=self.seed * 100 + k,
                battery=battery,
            )
            czt = EmulatedGR1(
                f"GR1A-{k + 1:04d}",
                device_dir=device_dir,
                seed=self.seed * 100 + 10 + k,
                tick_s=GR1_TICK_S,
            )
            clyc = ClycUnit(
                f"EMO-{k + 1:04d}", device_dir, seed=self.seed * 100 + 20 + k, model=self.clyc_model
            )
            manifest = DroneManifest(
                uas_id, k + 1, autopilot_port, telemetry_port, str(device_dir), lat, lon, alt
            )
            self.drones.append(WorldDrone(k, uas_id, autopilot, czt, clyc, manifest))
        world = WorldManifest(
            self.datum.lat_deg,
            self.datum.lon_deg,
            self.datum.alt_m,
            [d.manifest for d in self.drones],
        )
        path = self.run_dir / "world.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(msgspec.json.encode(world))
        tmp.replace(path)

    def update_devices(self, t_s: float) -> list[tuple[float, float, float, float, float]]:
        """Set every device's rates from the field where its drone will be mid-tick.

        The detectors hold these rates until the next tick (`TICK_S`): taken at the tick's
        start, the counts of a drone flying at 2 m/s would lag their position by half a tick
        (0.1 m, one way on eastbound lanes and the other on westbound ones, which splits a
        source in two); taken at the middle, on the current velocity, they do not.

        Returns (east, north, up, gamma_cps, neutron_cps) per drone at `t_s`, for the truth log.
        """
        background = self.gamma_field.background_cps
        clyc_scale = self.scenario.neutron.clyc_gamma_scale if self.scenario.neutron else 3.0
        half_s = 0.5 * TICK_S
        truth = []
        for drone in self.drones:
            east, north, up = drone.autopilot.true_position_enu(self.datum, half_s)
            t_mid_s = t_s + half_s
            gamma = float(self.gamma_field.rate_cps(east, north, t_mid_s))
            neutron = float(self.neutrons.rate_cps(east, north, t_mid_s))
            counted = self.counted_by_nuclide(east, north, t_mid_s, gamma)
            decays = drone.set_czt_scene(self.scene, counted, background)
            drone.clyc.set_rates(gamma * clyc_scale, neutron, self.scene.clyc_line_weights(decays))
            east, north, up = drone.autopilot.true_position_enu(self.datum)
            gamma_now = float(self.gamma_field.rate_cps(east, north, t_s))
            neutron_now = float(self.neutrons.rate_cps(east, north, t_s))
            truth.append((east, north, up, gamma_now, neutron_now))
        return truth

    def counted_by_nuclide(
        self, east_m: float, north_m: float, t_s: float, total_cps: float
    ) -> np.ndarray:
        """The field's counted rate at a point split by the scene's nuclides (background out;
        a grid's rate, which names no nuclide, counts as Cs-137 as it always has)."""
        per_source = self.gamma_field.source_rates_cps(east_m, north_m, t_s)
        counted = rates_by_nuclide(per_source, self.source_nuclides, self.scene.nuclides)
        rest = total_cps - self.gamma_field.background_cps - float(counted.sum())
        if rest > 0.0 and "Cs137" in self.scene.nuclides:
            counted[self.scene.nuclides.index("Cs137")] += rest
        return counted

    def apply_faults(self) -> None:
        """Apply `faults.json` when it changed (see the module docstring)."""
        path = self.run_dir / FAULTS_FILE
        try:
            mtime = path.stat().st_mtime_ns
        except FileNotFoundError:
            return
        if mtime == self._faults_mtime:
            return
        self._faults_mtime = mtime
        try:
            faults = msgspec.json.decode(path.read_bytes(), type=dict[str, DroneFaults])
        except (OSError, msgspec.DecodeError, msgspec.ValidationError) as error:
            log.error(
                "bad faults file", extra={"fields": {"path": str(path), "reason": str(error)}}
            )
            return
        by_id = {d.uas_id: d for d in self.drones}
        for uas, fault in faults.items():
            drone = by_id.get(uas)
            if drone is None:
                log.error("faults file names an unknown drone", extra={"fields": {"uas": uas}})
                continue
            if fault.gps is not None:
                drone.autopilot.set_gps(fault.gps)
            for name, unit, state in (
                ("czt", drone.czt, fault.czt),
                ("clyc", drone.clyc, fault.clyc),
            ):
                if state is not None and (state == "plugged") != unit.plugged:
                    fields = {"uas": uas, "sensor": name, "state": state}
                    log.info("fault injected", extra={"fields": fields})  # the instant, before
                    (unit.plug if state == "plugged" else unit.unplug)()
            log.info("faults applied", extra={"fields": {"uas": uas, **msgspec.to_builtins(fault)}})

    def apply_plug_events(self, t_s: float) -> None:
        while self._pending_events and self._pending_events[0].t_s <= t_s:
            event = self._pending_events.pop(0)
            drone = self.drones[event.uas]
            unit = drone.czt if event.sensor == "czt" else drone.clyc
            (unit.unplug if event.action == "unplug" else unit.plug)()
            log.info(
                "plug event",
                extra={
                    "fields": {"uas": drone.uas_id, "sensor": event.sensor, "action": event.action}
                },
            )

    async def run(self, stop: asyncio.Event) -> None:
        """Start the emulators, follow the field at 10 Hz, log the truth; stop cleanly."""
        for drone in self.drones:
            await drone.autopilot.start()
        self.update_devices(0.0)
        for drone in self.drones:
            drone.czt.plug()
            drone.clyc.plug()
        loop = asyncio.get_running_loop()
        start = loop.time()
        truth_path = self.run_dir / "truth.csv"
        try:
            with truth_path.open("w", newline="") as handle:
                writer = csv.writer(handle)
                header = ["t_s", "t_ns"]
                for drone in self.drones:
                    header += [f"{drone.uas_id}_{c}" for c in ("x_m", "y_m", "z_m", "cps", "ncps")]
                writer.writerow(header)
                while not stop.is_set():
                    t_s = loop.time() - start
                    self.apply_plug_events(t_s)
                    self.apply_faults()
                    row: list[float | int] = [round(t_s, 3), time.time_ns()]
                    for values in self.update_devices(t_s):
                        row += [round(v, 4) for v in values]
                    writer.writerow(row)
                    handle.flush()
                    try:
                        await asyncio.wait_for(stop.wait(), TICK_S)
                    except TimeoutError:
                        continue
        finally:
            for drone in self.drones:
                drone.czt.unplug()
                drone.clyc.unplug()
                await drone.autopilot.stop()
