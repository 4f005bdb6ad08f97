"""A small emulated fleet to break on purpose, and the faults the chaos suite injects.

`ChaosFleet` is `radswarm demo`'s machinery (`services.fleet.demo.Demo`: every service its own
process, every drone's radio link through a `LinkProxy`) plus what a test needs to watch and
break it from outside:

- observers: one Zenoh client session on the ground router and one on every drone router,
  recording (wall-clock ns) liveliness changes, swarm commands, health and fused measurements
  as each side sees them — the drone side sees what the ground cannot during an outage;
- the world's truth (`run/truth.csv`, 10 Hz true positions) to tell whether a drone moves;
- faults: link cut / fade / heal (the proxies), SIGKILL and restart of any process (routers
  restart on the port they had, so their clients reconnect), and the world's `faults.json`
  (GPS state, sensor unplug/replug).

Each fault function returns a `FaultResult` with what it measured: `detect_s` (fault → first
sign of it where it matters), `recover_s` (repair → service again), the fused `seq` windows
each drone produced meanwhile (to count what never reached the ground, from the ground
station's recording after the fleet stopped: `account_losses`). The tests check the promises
on these results; `bench/chaos.py` prints them.
"""

from __future__ import annotations

import asyncio
import csv
import itertools
import json
import math
import re
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import zenoh

from services.fleet.demo import Demo, DemoOptions, default_scenario_path
from services.fleet.processes import Child, ProcessGroup, radswarm
from shared import keys
from shared.mesh.codec import ANY_DECODER, DecodeError
from shared.mesh.profiles import client_config
from shared.messages import CountBatch, FusedMeasurement, Health, SwarmCommand
from shared.scenario import load_scenario
from shared.world_manifest import WorldManifest
from tests.chaos.netns import NetnsLink

FLEET = "chaos"
BRAINS = ("brain", "brain-b")
"""Two brain replicas: `brain` is started by the demo machinery, `brain-b` next to it."""
MOVING_MPS = 0.3
"""Below this true speed a drone is holding (the formation moves at ≥ 0.5 m/s while mapping)."""


START_TIMEOUT_S = 90.0
"""How long a process may take to come up (imports on a loaded 2-core machine)."""


class _PatientDemo(Demo):
    """The demo's start-up with waits long enough for a machine loaded by other work."""

    async def wait_for_world(
        self, world: Child, timeout_s: float = START_TIMEOUT_S
    ) -> WorldManifest:
        return await super().wait_for_world(world, timeout_s)


class _PatientChild(Child):
    async def wait_for_log(
        self, predicate: str, timeout_s: float = START_TIMEOUT_S
    ) -> dict[str, object]:
        return await super().wait_for_log(predicate, max(timeout_s, START_TIMEOUT_S))


@dataclass
class _ChaosGroup(ProcessGroup):
    """The demo's process group with patient children and, with a namespace link
    (tests/chaos/netns.py), the routers moved onto it: the ground router listens on the root
    end of the veth, every drone router runs inside the namespace and dials the ground across
    it (not through a proxy)."""

    netns: NetnsLink | None = None

    def start(self, name: str, argv: list[str], *, restartable: bool = True) -> Child:
        if self.netns is not None and name.startswith("router-"):
            argv = self._on_netns(name, argv)
        child = _PatientChild(name, argv, self.log_dir / f"{name}.log", restartable=restartable)
        child.start()
        self.children.append(child)
        return child

    def _on_netns(self, name: str, argv: list[str]) -> list[str]:
        assert self.netns is not None
        out = list(argv)
        listen = out.index("--listen") + 1
        if name == "router-ground":
            out[listen] = f"tcp/{self.netns.root_ip}:0"
            return out
        ground = next(c for c in self.children if c.name == "router-ground")
        port = int(_router_endpoint(ground).rsplit(":", 1)[1])
        self.netns.ground_port = port
        out[listen] = f"tcp/{self.netns.ns_ip}:0"
        out[out.index("--connect") + 1] = f"tcp/{self.netns.root_ip}:{port}"
        return [*self.netns.prefix(), *out]


def now_ns() -> int:
    return time.time_ns()


@dataclass
class Observer:
    """What one router's side of the mesh sees, stamped with the wall clock on arrival."""

    endpoint: str
    uas: keys.IdOrAny = keys.ANY
    """The drone whose streams are watched (ANY: every drone's fused and health only)."""
    tokens: list[tuple[int, str, bool]] = field(default_factory=list)
    commands: list[tuple[int, SwarmCommand]] = field(default_factory=list)
    health: list[tuple[int, Health]] = field(default_factory=list)
    fused: list[tuple[int, FusedMeasurement]] = field(default_factory=list)
    counts: list[tuple[int, CountBatch]] = field(default_factory=list)

    def open(self) -> None:
        self.session = zenoh.open(client_config(self.endpoint))
        f, u = FLEET, self.uas
        watched = [keys.swarm_cmd(f), keys.ground_health(f), keys.fused(f, u), keys.health(f, u)]
        if u is not keys.ANY:
            watched.append(keys.sensor_counts(f, u, keys.ANY))
        self._subscribers = [self.session.declare_subscriber(k, self._on_sample) for k in watched]
        self._tokens = self.session.liveliness().declare_subscriber(
            keys.fleet_all(f), self._on_token, history=True
        )

    def close(self) -> None:
        if not hasattr(self, "session"):
            return  # never opened (the fleet failed to start)
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._tokens.undeclare()
        self.session.close()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        t = now_ns()
        try:
            message = ANY_DECODER.decode(sample.payload.to_bytes())
        except DecodeError:
            return
        if isinstance(message, SwarmCommand):
            self.commands.append((t, message))
        elif isinstance(message, Health):
            self.health.append((t, message))
        elif isinstance(message, FusedMeasurement):
            self.fused.append((t, message))
        elif isinstance(message, CountBatch):
            self.counts.append((t, message))

    def _on_token(self, sample: zenoh.Sample) -> None:
        self.tokens.append((now_ns(), str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

    def token_change(self, key: str, alive: bool, after_ns: int) -> int | None:
        """When `key` last became alive/dead after `after_ns` (first such change)."""
        return next(
            (t for t, k, a in list(self.tokens) if t >= after_ns and k == key and a == alive), None
        )

    def first_command(self, after_ns: int, brain_id: str | None = None) -> int | None:
        return next(
            (
                t
                for t, c in list(self.commands)
                if t >= after_ns and (brain_id is None or c.brain_id == brain_id)
            ),
            None,
        )

    def first_fused(self, uas: str, after_ns: int, live_only: bool = True) -> int | None:
        """First fused sample of `uas` arriving after `after_ns` taken after it (live, not a
        recovered old one) — when the stream is back."""
        return next(
            (
                t
                for t, m in list(self.fused)
                if t >= after_ns and m.uas_id == uas and (not live_only or m.t_ns >= after_ns)
            ),
            None,
        )

    def health_of(self, service: str, uas: str = "", after_ns: int = 0) -> list[tuple[int, Health]]:
        return [
            (t, h)
            for t, h in list(self.health)
            if t >= after_ns and h.service == service and h.uas_id == uas
        ]


@dataclass
class FaultResult:
    """One injected fault and what was measured about it (times in s, None: never seen)."""

    fault: str
    detect_s: float | None
    recover_s: float | None
    windows: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Per drone, the fused seqs [lo, hi] it produced from the fault until the recovery."""
    extra: dict[str, Any] = field(default_factory=dict)
    lost: int | None = None
    """Fused measurements of `windows` that never reached the ground recorder."""

    def as_json(self) -> dict[str, Any]:
        return {
            "fault": self.fault,
            "detect_s": _round(self.detect_s),
            "recover_s": _round(self.recover_s),
            "lost": self.lost,
            **{k: _round(v) if isinstance(v, float) else v for k, v in self.extra.items()},
        }


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 3)


def agent_holding_at(observer: Observer, uas: str, after_ns: int) -> int | None:
    """When the agent first reported (health, 1 Hz) that it holds for lack of swarm commands."""
    return next(
        (
            h.t_ns
            for _, h in observer.health_of("agent", uas, after_ns)
            if h.detail.startswith("holding: no swarm command")
        ),
        None,
    )


def seconds(t0_ns: int, t1_ns: int | None) -> float | None:
    return None if t1_ns is None else (t1_ns - t0_ns) * 1e-9


class ChaosFleet:
    """The demo fleet (N drones, two brain replicas), its observers, and the fault levers."""

    def __init__(
        self, out_dir: Path, drones: int = 4, seed: int = 1, netns: NetnsLink | None = None
    ) -> None:
        scenario_path = default_scenario_path()
        scenario, _ = load_scenario(scenario_path)
        options = DemoOptions(
            scenario=scenario_path,
            drones=drones,
            duration_s=3600.0,
            out_dir=out_dir,
            seed=seed,
            fleet=FLEET,
            live=False,
        )
        self.demo = _PatientDemo(options, scenario, scenario_path)
        self.demo.group = _ChaosGroup(self.demo.out / "logs", netns=netns)
        self.uas = [f"uas{k}" for k in range(drones)]
        self.ground: Observer | None = None
        self.drone: dict[str, Observer] = {}
        self.router_endpoints: dict[str, str] = {}
        self.faults: dict[str, dict[str, str]] = {}
        self.kills: list[tuple[int, str]] = []
        """(time, process name) of every SIGKILL."""
        self.started_ns = 0
        self.stopped = False

    @property
    def out(self) -> Path:
        return self.demo.out

    async def start(self) -> None:
        await self.demo.start()
        self.demo.group.start(
            BRAINS[1],
            radswarm(
                "swarm", "--fleet", FLEET, "--router", self.demo.ground_endpoint, "--id", BRAINS[1]
            ),
        )
        for child in self.demo.group.children:
            if child.name.startswith("router-"):
                self.router_endpoints[child.name] = _router_endpoint(child)
        self.ground = Observer(self.demo.ground_endpoint)
        self.ground.open()
        for uas in self.uas:
            observer = Observer(self.router_endpoints[f"router-{uas}"], uas)
            observer.open()
            self.drone[uas] = observer
        self.started_ns = now_ns()

    async def wait_flying(self, timeout_s: float = 90.0, moving: bool = True) -> None:
        """Until every drone's agent flies on the brain's commands (its latest health says
        so) and, with `moving`, every drone moves (a lone drone sees no gradient: it hovers)."""

        def on_commands(uas: str) -> bool:
            health = self.drone[uas].health_of("agent", uas)
            return bool(health) and health[-1][1].detail.startswith("flying")

        def ready() -> bool:
            flying = all(on_commands(u) for u in self.uas)
            return flying and (not moving or self.all_moving())

        if await wait_until(ready, timeout_s) is None:
            raise TimeoutError(f"the fleet is not flying after {timeout_s} s: see {self.out}/logs")

    async def shutdown(self) -> None:
        self.stopped = True
        for observer in [self.ground, *self.drone.values()]:
            if observer is not None:
                observer.close()
        await self.demo.shutdown()

    # --- levers ----------------------------------------------------------------------------

    def child(self, name: str) -> Child:
        return next(c for c in self.demo.group.children if c.name == name)

    async def kill(self, name: str) -> int:
        """SIGKILL a process (no chance to clean up); returns the time of the kill."""
        child = self.child(name)
        t = now_ns()
        self.kills.append((t, name))
        child.signal(signal.SIGKILL)
        assert child.process is not None
        await asyncio.to_thread(child.process.wait)
        return t

    def restart(self, name: str) -> int:
        """Start a stopped process again, as systemd would (a router on its old port)."""
        child = self.child(name)
        if name in self.router_endpoints:
            child.argv = _pinned(child.argv, self.router_endpoints[name])
        child.start()
        return now_ns()

    def set_faults(self, uas: str, **faults: str) -> None:
        """Merge faults for one drone into the world's `faults.json` (atomically)."""
        self.faults.setdefault(uas, {}).update(faults)
        path = self.demo.run_dir / "faults.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.faults))
        tmp.replace(path)

    # --- truth -----------------------------------------------------------------------------

    def truth(self) -> list[dict[str, float]]:
        with (self.demo.run_dir / "truth.csv").open(newline="") as handle:
            rows = list(csv.DictReader(handle))
        return [{k: float(v) for k, v in row.items() if v} for row in rows[:-1]]

    def speeds(self, uas: str, after_ns: int = 0) -> list[tuple[int, float]]:
        """True horizontal speed of a drone (m/s) at each truth row after `after_ns`."""
        out = []
        rows = [r for r in self.truth() if r["t_ns"] >= after_ns - 200_000_000]
        for a, b in itertools.pairwise(rows):
            dt = (b["t_ns"] - a["t_ns"]) * 1e-9
            if dt > 0:
                d = math.hypot(b[f"{uas}_x_m"] - a[f"{uas}_x_m"], b[f"{uas}_y_m"] - a[f"{uas}_y_m"])
                out.append((int(b["t_ns"]), d / dt))
        return [(t, v) for t, v in out if t >= after_ns]

    def stopped_at(self, uas: str, after_ns: int) -> int | None:
        """When the drone's true speed first fell below `MOVING_MPS` after `after_ns`."""
        return next((t for t, v in self.speeds(uas, after_ns) if v < MOVING_MPS), None)

    def moving_at(self, uas: str, after_ns: int) -> int | None:
        """When the drone first moved again (two truth rows above `MOVING_MPS`)."""
        s = self.speeds(uas, after_ns)
        return next((t for (t, v), (_, w) in itertools.pairwise(s) if min(v, w) > MOVING_MPS), None)

    def all_moving(self) -> bool:
        after = now_ns() - 1_000_000_000
        return all(self.moving_at(u, after) is not None for u in self.uas)

    def fused_seq(self, uas: str) -> int:
        """The newest fused seq of a drone, as its own router sees it."""
        seqs = [m.seq for _, m in list(self.drone[uas].fused) if m.uas_id == uas]
        return max(seqs) if seqs else -1

    def world_log_time(self, msg: str, after_ns: int, **fields: str) -> int | None:
        """Wall time (ns) of the world's first log line `msg` with `fields` after `after_ns`."""
        return log_time(self.child("world").log_path, msg, after_ns, **fields)


def log_time(path: Path, msg: str, after_ns: int, **fields: str) -> int | None:
    for line in path.read_text(errors="replace").splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if record.get("msg") != msg or any(record.get(k) != v for k, v in fields.items()):
            continue
        t = int(datetime.fromisoformat(record["t"].replace("Z", "+00:00")).timestamp() * 1e9)
        if t >= after_ns - 1_000_000:  # the log's times are to the ms
            return t
    return None


def _router_endpoint(child: Child) -> str:
    for line in child.log_path.read_text().splitlines():
        record = json.loads(line)
        if record.get("msg") == "router up":
            return str(record["listen"][0])
    raise RuntimeError(f"{child.name}: no endpoint in {child.log_path}")


def _pinned(argv: list[str], endpoint: str) -> list[str]:
    """The router's argv listening on the endpoint it had (not port 0)."""
    out = list(argv)
    index = out.index("--listen")
    out[index + 1] = endpoint
    return out


async def wait_until(
    predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.05
) -> int | None:
    """Poll until `predicate()`; the wall time when it held, None on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return now_ns()
        await asyncio.sleep(step_s)
    return None


# --- the faults -----------------------------------------------------------------------------


async def link_outage(fleet: ChaosFleet, uas: str, mode: str, outage_s: float) -> FaultResult:
    """Cut or fade one drone's link for `outage_s`, then heal it.

    detect_s: fault → the drone side sees the ground station's token vanish (its lease);
    agent_hold_s: fault → the agent's health reports that it holds (1 Hz health);
    hold_s: fault → the drone's true speed falls below `MOVING_MPS` (it has stopped);
    recover_s: heal → the first live fused sample of the drone at the ground;
    resume_s: heal → the agent's health says it flies on swarm commands again (1 Hz health);
    moving_again_s: heal → the drone's true speed is above `MOVING_MPS` again.
    """
    assert fleet.ground is not None
    proxy = fleet.demo.proxies[uas]
    ground_token = keys.ground_service_token(FLEET, "ground-station")
    lo = fleet.fused_seq(uas) + 1
    t_fault = now_ns()
    (proxy.cut if mode == "cut" else proxy.fade)()
    await asyncio.sleep(outage_s)
    t_heal = now_ns()
    proxy.heal()
    hi = fleet.fused_seq(uas)
    back = await wait_until(lambda: fleet.ground.first_fused(uas, t_heal) is not None, 20.0)
    observer = fleet.drone[uas]

    def flying() -> int | None:
        return next(
            (
                t
                for t, h in observer.health_of("agent", uas, t_heal)
                if h.detail.startswith("flying") and h.status == "ok"
            ),
            None,
        )

    await wait_until(lambda: flying() is not None, 20.0)
    moving = await wait_until(lambda: fleet.moving_at(uas, t_heal) is not None, 20.0)
    return FaultResult(
        f"link {mode} {outage_s:g} s ({uas})",
        detect_s=seconds(t_fault, observer.token_change(ground_token, False, t_fault)),
        recover_s=seconds(t_heal, fleet.ground.first_fused(uas, t_heal) if back else None),
        windows={uas: (lo, hi)},
        extra={
            "agent_hold_s": seconds(t_fault, agent_holding_at(observer, uas, t_fault)),
            "hold_s": seconds(t_fault, fleet.stopped_at(uas, t_fault)),
            "resume_s": seconds(t_heal, flying()),
            "moving_again_s": seconds(t_heal, fleet.moving_at(uas, t_heal) if moving else None),
            "outage_s": outage_s,
        },
    )


async def link_flapping(
    fleet: ChaosFleet, uas: str, cycles: int = 5, down_s: float = 1.0, up_s: float = 1.0
) -> FaultResult:
    """Cut and heal the link `cycles` times; recover_s from the last heal."""
    assert fleet.ground is not None
    proxy = fleet.demo.proxies[uas]
    lo = fleet.fused_seq(uas) + 1
    t_fault = now_ns()
    for _ in range(cycles):
        proxy.cut()
        await asyncio.sleep(down_s)
        proxy.heal()
        await asyncio.sleep(up_s)
    t_heal = now_ns() - round(up_s * 1e9)
    await wait_until(lambda: fleet.ground.first_fused(uas, t_heal) is not None, 20.0)
    ground_token = keys.ground_service_token(FLEET, "ground-station")
    return FaultResult(
        f"link flapping {cycles}x ({down_s:g} s down, {up_s:g} s up) ({uas})",
        detect_s=seconds(t_fault, fleet.drone[uas].token_change(ground_token, False, t_fault)),
        recover_s=seconds(t_heal, fleet.ground.first_fused(uas, t_heal)),
        windows={uas: (lo, fleet.fused_seq(uas))},
    )


async def kill_and_restart(
    fleet: ChaosFleet, uas: str, service: str, down_s: float = 1.0
) -> FaultResult:
    """SIGKILL one drone service, restart it after `down_s`.

    detect_s: kill → its service token vanishes at the drone router;
    recover_s: restart → its service token is back (and, for fusion, live fused at the ground);
    others_ok: every other drone's fused stream went on at the ground during the outage.
    """
    assert fleet.ground is not None
    name = f"{uas}-{service}"
    observer = fleet.drone[uas]
    token = keys.service_token(FLEET, uas, service)
    lo = fleet.fused_seq(uas) + 1
    t_kill = await fleet.kill(name)
    await asyncio.sleep(down_s)
    t_restart = fleet.restart(name)
    back = await wait_until(lambda: observer.token_change(token, True, t_restart) is not None, 30.0)
    if service == "fusion":
        await wait_until(lambda: fleet.ground.first_fused(uas, t_restart) is not None, 30.0)
    others = [u for u in fleet.uas if u != uas]
    others_ok = all(fleet.ground.first_fused(u, t_kill + 200_000_000) is not None for u in others)
    recover = observer.token_change(token, True, t_restart) if back else None
    return FaultResult(
        f"SIGKILL {service} ({uas})",
        detect_s=seconds(t_kill, observer.token_change(token, False, t_kill)),
        recover_s=seconds(t_restart, recover),
        windows={uas: (lo, fleet.fused_seq(uas))},
        extra={"others_ok": others_ok, "alive": fleet.child(name).alive()},
    )


async def router_restart(fleet: ChaosFleet, name: str, down_s: float = 1.0) -> FaultResult:
    """SIGKILL a router and start it again on its port.

    detect_s: kill → the ground observer sees a drone's agent token vanish (for the ground
    router: the drone side sees the ground station's token vanish);
    recover_s: restart → live fused samples of every drone at the ground again.
    """
    assert fleet.ground is not None
    lo = {u: fleet.fused_seq(u) + 1 for u in fleet.uas}
    t_kill = await fleet.kill(name)
    await asyncio.sleep(down_s)
    t_restart = fleet.restart(name)
    uas_hit = fleet.uas if name == "router-ground" else [name.removeprefix("router-")]
    ok = await wait_until(
        lambda: all(fleet.ground.first_fused(u, t_restart) is not None for u in uas_hit), 40.0
    )
    if name == "router-ground":
        token = keys.ground_service_token(FLEET, "ground-station")
        detect = fleet.drone[fleet.uas[0]].token_change(token, False, t_kill)
    else:
        detect = fleet.ground.token_change(keys.uas_alive(FLEET, uas_hit[0]), False, t_kill)
    recover = max(fleet.ground.first_fused(u, t_restart) or 0 for u in uas_hit) if ok else None
    return FaultResult(
        f"{name} restart",
        detect_s=seconds(t_kill, detect),
        recover_s=seconds(t_restart, recover),
        windows={u: (lo[u], fleet.fused_seq(u)) for u in uas_hit},
    )


async def sensor_replug(
    fleet: ChaosFleet, uas: str, sensor: str, out_s: float = 1.5
) -> FaultResult:
    """Unplug a sensor in the world, replug it after `out_s`.

    detect_s: unplug (the world's log line just before it) → the sensor's token vanishes at
    the drone router; recover_s: replug (likewise) → the first count batch of the new session
    at the drone router (streaming again); same_process: the sensor service never restarted.
    """
    observer = fleet.drone[uas]
    name = f"{uas}-sensor-{sensor}"
    pid = fleet.child(name).pid
    prefix = keys.sensor_token(FLEET, uas, f"{sensor}-X")[: -len("X")]
    token = next(k for _, k, a in reversed(observer.tokens) if a and k.startswith(prefix))
    t0 = now_ns()
    fleet.set_faults(uas, **{sensor: "unplugged"})
    await wait_until(lambda: observer.token_change(token, False, t0) is not None, 10.0)
    t_unplug = fleet.world_log_time("fault injected", t0, uas=uas, sensor=sensor, state="unplugged")
    t_gone = observer.token_change(token, False, t0)
    await asyncio.sleep(out_s)
    t1 = now_ns()
    fleet.set_faults(uas, **{sensor: "plugged"})

    def first_batch() -> int | None:
        return next(
            (
                t
                for t, b in list(observer.counts)
                if t >= t1 and b.sensor_id.startswith(sensor) and b.t_ns >= t1
            ),
            None,
        )

    await wait_until(lambda: first_batch() is not None, 10.0)
    t_plug = fleet.world_log_time("fault injected", t1, uas=uas, sensor=sensor, state="plugged")
    t_token = observer.token_change(token, True, t1)
    return FaultResult(
        f"{sensor} unplug + replug ({uas})",
        detect_s=seconds(t_unplug, t_gone) if t_unplug else None,
        recover_s=seconds(t_plug, first_batch()) if t_plug else None,
        extra={
            "token_back_s": seconds(t_plug, t_token) if t_plug else None,
            "same_process": fleet.child(name).pid == pid and fleet.child(name).alive(),
        },
    )


def usable_members(fleet: ChaosFleet, after_ns: int) -> list[tuple[int, int, int]]:
    """(t, usable, members) from the active brain's health after `after_ns`."""
    assert fleet.ground is not None
    out = []
    for t, h in list(fleet.ground.health):
        match = USABLE.search(h.detail)
        if t >= after_ns and h.service in BRAINS and h.detail.startswith("active") and match:
            out.append((t, int(match.group(1)), int(match.group(2))))
    return out


USABLE = re.compile(r"(\d+) usable of (\d+) members")


async def rtk_loss(fleet: ChaosFleet, uas: str, lost_s: float = 4.0) -> FaultResult:
    """The drone's GPS drops from RTK to a plain 3D fix for `lost_s`, then RTK is back.

    detect_s: fault → the first fused measurement of the drone flagged with a non-RTK fix;
    recover_s: RTK back → the first RTK-fixed fused measurement again;
    usable_max: the most members the active brain used meanwhile (must be < members);
    slots_min: the fewest formation slots commanded meanwhile (the formation holds: all).
    """
    assert fleet.ground is not None
    observer = fleet.drone[uas]
    t0 = now_ns()
    fleet.set_faults(uas, gps="3d")

    def flagged(after: int, rtk: bool) -> int | None:
        return next(
            (
                t
                for t, m in list(observer.fused)
                if t >= after and m.t_ns >= after and (m.fix == "rtk_fixed") == rtk
            ),
            None,
        )

    await wait_until(lambda: flagged(t0, rtk=False) is not None, 10.0)
    t_detect = flagged(t0, rtk=False)
    await asyncio.sleep(lost_s)
    t1 = now_ns()
    fleet.set_faults(uas, gps="rtk_fixed")
    await wait_until(lambda: flagged(t1, rtk=True) is not None, 10.0)
    window_start = (t_detect or t0) + 2_500_000_000  # the brain's last RTK reading ages out
    usable = [u for t, u, _ in usable_members(fleet, window_start) if t <= t1]
    members = [m for t, _, m in usable_members(fleet, window_start) if t <= t1]
    slots = [len(c.slots) for t, c in list(fleet.ground.commands) if t0 <= t <= t1]
    return FaultResult(
        f"RTK lost ({uas})",
        detect_s=seconds(t0, t_detect),
        recover_s=seconds(t1, flagged(t1, rtk=True)),
        extra={
            "usable_max": max(usable) if usable else None,
            "members": max(members) if members else None,
            "slots_min": min(slots) if slots else None,
            "uas_in_slots": all(
                uas in {s.uas_id for s in c.slots}
                for t, c in list(fleet.ground.commands)
                if t0 <= t <= t1
            ),
        },
    )


def slot_spacing_rad(command: SwarmCommand) -> list[float]:
    """Angles between neighbouring slots about the centre (even spacing: all 2π/n)."""
    angles = sorted(
        math.atan2(s.north_m - command.center_north_m, s.east_m - command.center_east_m)
        for s in command.slots
    )
    return [(b - a) % (2 * math.pi) for a, b in zip(angles, [*angles[1:], angles[0]], strict=True)]


async def drone_lost(fleet: ChaosFleet, uas: str, lost_s: float = 6.0) -> FaultResult:
    """One drone disappears (its link cut for `lost_s`), then comes back.

    detect_s: cut → the first command with one slot fewer;
    recover_s: heal → the first command with every drone in a slot again;
    spacing_err_rad: worst deviation from even spacing in the commands without it;
    centre_moved_m: how far the commanded centre went while the drone was gone.
    """
    assert fleet.ground is not None
    n = len(fleet.uas)
    lo = fleet.fused_seq(uas) + 1
    t0 = now_ns()
    fleet.demo.proxies[uas].cut()
    await asyncio.sleep(lost_s)
    t1 = now_ns()
    fleet.demo.proxies[uas].heal()
    hi = fleet.fused_seq(uas)

    def with_slots(after: int, count: int) -> list[tuple[int, SwarmCommand]]:
        return [
            (t, c) for t, c in list(fleet.ground.commands) if t >= after and len(c.slots) == count
        ]

    await wait_until(lambda: bool(with_slots(t1, n)), 20.0)
    fewer = [(t, c) for t, c in with_slots(t0, n - 1) if t <= t1]
    settled = [c for t, c in fewer if t >= fewer[0][0] + 3_000_000_000] if fewer else []
    errors = [abs(gap - 2 * math.pi / (n - 1)) for c in settled[-5:] for gap in slot_spacing_rad(c)]
    moved = (
        math.hypot(
            fewer[-1][1].center_east_m - fewer[0][1].center_east_m,
            fewer[-1][1].center_north_m - fewer[0][1].center_north_m,
        )
        if fewer
        else None
    )
    back = with_slots(t1, n)
    return FaultResult(
        f"one of {n} drones lost ({uas}, {lost_s:g} s)",
        detect_s=seconds(t0, fewer[0][0] if fewer else None),
        recover_s=seconds(t1, back[0][0] if back else None),
        windows={uas: (lo, hi)},
        extra={
            "spacing_err_rad": max(errors) if errors else None,
            "centre_moved_m": moved,
            "lost_uas_absent": all(uas not in {s.uas_id for s in c.slots} for _, c in fewer),
        },
    )


async def brain_failover(fleet: ChaosFleet) -> FaultResult:
    """SIGKILL the active brain replica; the standby takes over; the killed one restarts and
    stays standby (no pre-emption).

    detect_s: kill → its leader token vanishes at the ground;
    recover_s: kill → the first command of the other replica;
    gap_s: the longest silence of `swarm/cmd` around the takeover;
    old_after_restart: commands of the restarted replica in the 3 s after it settled (0).
    """
    assert fleet.ground is not None
    ground = fleet.ground
    active = ground.commands[-1][1].brain_id
    standby = next(b for b in BRAINS if b != active)
    t_kill = await fleet.kill(active)
    await wait_until(lambda: ground.first_command(t_kill, standby) is not None, 10.0)
    t_takeover = ground.first_command(t_kill, standby)
    await asyncio.sleep(1.0)
    t_restart = fleet.restart(active)
    token = keys.swarm_leader(FLEET, active)
    candidate = f"{keys.fleet_prefix(FLEET)}/swarm/candidate/{active}"
    await wait_until(lambda: ground.token_change(candidate, True, t_restart) is not None, 30.0)
    t_back = ground.token_change(candidate, True, t_restart) or now_ns()
    await asyncio.sleep(1.0 + 3.0)  # its settling, then 3 s in which it must stay quiet
    times = [t for t, _ in list(ground.commands) if t_kill - 1_000_000_000 <= t]
    gaps = [(b - a) * 1e-9 for a, b in itertools.pairwise(times)]
    return FaultResult(
        f"brain {active} SIGKILL (standby {standby})",
        detect_s=seconds(t_kill, ground.token_change(token, False, t_kill)),
        recover_s=seconds(t_kill, t_takeover),
        extra={
            "gap_s": max(gaps) if gaps else None,
            "old_after_restart": sum(
                1 for t, c in list(ground.commands) if t >= t_back and c.brain_id == active
            ),
            "new_leader": standby,
        },
    )


async def brains_lost(fleet: ChaosFleet, out_s: float = 6.0) -> FaultResult:
    """Every brain replica SIGKILLed: the agents hold; restarted, the mission continues.

    detect_s: kill → the last agent reports that it holds (health);
    stopped_s: kill → the slowest drone's true speed below `MOVING_MPS`;
    recover_s: restart → the first command again.
    """
    assert fleet.ground is not None
    t_kill = now_ns()
    for brain in BRAINS:
        await fleet.kill(brain)
    await asyncio.sleep(out_s)
    stopped = [fleet.stopped_at(u, t_kill) for u in fleet.uas]
    holding = [agent_holding_at(fleet.drone[u], u, t_kill) for u in fleet.uas]
    t_restart = now_ns()
    for brain in BRAINS:
        fleet.restart(brain)
    await wait_until(lambda: fleet.ground.first_command(t_restart) is not None, 30.0)
    moving = await wait_until(
        lambda: all(fleet.moving_at(u, t_restart) is not None for u in fleet.uas), 30.0
    )
    return FaultResult(
        "every brain replica SIGKILL",
        detect_s=None if None in holding else seconds(t_kill, max(h for h in holding if h)),
        recover_s=seconds(t_restart, fleet.ground.first_command(t_restart)),
        extra={
            "stopped_s": None if None in stopped else seconds(t_kill, max(s for s in stopped if s)),
            "all_held": None not in stopped and None not in holding,
            "moving_again_s": seconds(t_restart, moving),
            "brains": sorted(
                {c.brain_id for t, c in list(fleet.ground.commands) if t >= t_restart}
            ),
        },
    )


async def ground_station_restart(fleet: ChaosFleet, down_s: float = 1.0) -> FaultResult:
    """SIGKILL the ground station and restart it: it re-serves the mission, records again and
    fills its recording from the drones' fused history (nothing it had is lost).

    detect_s: kill → its token vanishes at a drone; recover_s: restart → its health again.
    """
    assert fleet.ground is not None
    token = keys.ground_service_token(FLEET, "ground-station")
    lo = {u: fleet.fused_seq(u) + 1 for u in fleet.uas}
    t_kill = await fleet.kill("ground-station")
    await asyncio.sleep(down_s)
    t_restart = fleet.restart("ground-station")
    observer = fleet.drone[fleet.uas[0]]
    await wait_until(
        lambda: bool(fleet.ground.health_of("ground-station", after_ns=t_restart)), 30.0
    )
    back = fleet.ground.health_of("ground-station", after_ns=t_restart)
    return FaultResult(
        "SIGKILL ground-station",
        detect_s=seconds(t_kill, observer.token_change(token, False, t_kill)),
        recover_s=seconds(t_restart, back[0][0] if back else None),
        windows={u: (lo[u], fleet.fused_seq(u)) for u in fleet.uas},
        extra={"mission_kept": (fleet.out / "mission.1.mcap").exists()},
    )


# --- after the fleet stopped ------------------------------------------------------------------


def ground_fused(out: Path) -> dict[str, set[int]]:
    """Every fused seq the ground station recorded, per drone (all its MCAP files; the one a
    SIGKILLed station left is read up to where it was cut off)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    held: dict[str, set[int]] = {}
    for path in sorted(out.glob("mission*.mcap")):
        fused_channels: set[int] = set()
        with path.open("rb") as handle:
            try:
                for record in StreamReader(handle).records:
                    if isinstance(record, Channel) and record.topic.endswith("/fused"):
                        fused_channels.add(record.id)
                    elif isinstance(record, Message) and record.channel_id in fused_channels:
                        data = json.loads(record.data)
                        held.setdefault(data["uas_id"], set()).add(int(data["seq"]))
            except (McapError, EOFError) as error:  # a recording cut off by SIGKILL
                print(
                    f"{path.name}: read up to its cut-off ({type(error).__name__})", file=sys.stderr
                )
    return held


def account_losses(out: Path, results: list[FaultResult]) -> None:
    """Fill `lost` of every result: its windows' seqs the ground never recorded."""
    held = ground_fused(out)
    for result in results:
        result.lost = sum(
            sum(1 for seq in range(lo, hi + 1) if seq not in held.get(uas, set()))
            for uas, (lo, hi) in result.windows.items()
        )


def leader_runs(fleet: ChaosFleet) -> list[tuple[int, int, str]]:
    """The `swarm/cmd` stream at the ground as runs of one brain id: (first t, last t, id)."""
    assert fleet.ground is not None
    runs: list[tuple[int, int, str]] = []
    for t, c in list(fleet.ground.commands):
        if runs and runs[-1][2] == c.brain_id:
            runs[-1] = (runs[-1][0], t, c.brain_id)
        else:
            runs.append((t, t, c.brain_id))
    return runs


def never_two(fleet: ChaosFleet) -> list[str]:
    """Violations of "one active brain at a time": every change of the commanding brain must
    follow a SIGKILL of the previous one (after its last command, before the new first)."""
    problems = []
    runs = leader_runs(fleet)
    for (_, last, old), (first, _, new) in itertools.pairwise(runs):
        killed = any(name == old and last - 500_000_000 <= t <= first for t, name in fleet.kills)
        if not killed:
            problems.append(f"{old} → {new} at {first} without {old} being killed")
    return problems


async def netns_loss(
    fleet: ChaosFleet, link: NetnsLink, percent: int, lossy_s: float
) -> FaultResult:
    """Random packet loss on the drone↔ground path (nftables), then healed.

    detect_s: None (nothing needs to notice: TCP retransmits); recover_s: heal → the first live
    fused sample at the ground; delivered_live: the share of the drone's fused measurements of
    the lossy period that reached the ground while it lasted (before any gap fill).
    """
    assert fleet.ground is not None
    uas = fleet.uas[0]
    lo = fleet.fused_seq(uas) + 1
    t0 = now_ns()
    link.loss(percent)
    await asyncio.sleep(lossy_s)
    t1 = now_ns()
    link.heal()
    hi = fleet.fused_seq(uas)
    await wait_until(lambda: fleet.ground.first_fused(uas, t1) is not None, 20.0)
    live = {m.seq for t, m in list(fleet.ground.fused) if t0 <= t <= t1 and m.uas_id == uas}
    return FaultResult(
        f"netns random loss {percent} % for {lossy_s:g} s ({uas})",
        detect_s=None,
        recover_s=seconds(t1, fleet.ground.first_fused(uas, t1)),
        windows={uas: (lo, hi)},
        extra={"delivered_live": len(live & set(range(lo, hi + 1))) / max(1, hi - lo + 1)},
    )


async def netns_fade(fleet: ChaosFleet, link: NetnsLink, fade_s: float) -> FaultResult:
    """Every packet of the drone↔ground path dropped (nftables) for `fade_s`, then healed.

    detect_s: fade → the drone side sees the ground station's token vanish (the lease);
    recover_s: heal → the first live fused sample at the ground.
    """
    assert fleet.ground is not None
    uas = fleet.uas[0]
    token = keys.ground_service_token(FLEET, "ground-station")
    lo = fleet.fused_seq(uas) + 1
    t0 = now_ns()
    link.fade()
    await asyncio.sleep(fade_s)
    t1 = now_ns()
    link.heal()
    hi = fleet.fused_seq(uas)
    await wait_until(lambda: fleet.ground.first_fused(uas, t1) is not None, 30.0)
    return FaultResult(
        f"netns silent fade {fade_s:g} s ({uas})",
        detect_s=seconds(t0, fleet.drone[uas].token_change(token, False, t0)),
        recover_s=seconds(t1, fleet.ground.first_fused(uas, t1)),
        windows={uas: (lo, hi)},
    )
