"""The agent's preflight queryable: gathers what the drone sees, answers `uas/{u}/preflight`.

Thin wiring around the pure checks (`preflight.py`). The agent is the natural place: it sees
the drone's mesh (its services' tokens and health, the sensors' tokens, info and counts) and
the autopilot (heartbeat, mode, battery, fix, time sync). What it gathers:

- liveliness of `uas/{u}/svc/*` and `uas/{u}/sensor/*`, the `uas/{u}/health` stream, and the
  `uas/{u}/sensor/*/counts` batches of the last 5 s;
- every 2 s (`PROBE_PERIOD_S`): a query of the mission (its round trip is the ground check) and
  of the `info` of each plugged sensor whose calibration is not known yet;
- at each query: the autopilot state, the certificate's expiry (`--pki`, the drone's identity)
  and the free space where the fused store lives (`--store`).
"""

from __future__ import annotations

import asyncio
import datetime as dt
import logging
import os
import shutil
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import zenoh

from services.swarm_ctrl.autopilot_link import AutopilotLink
from services.swarm_ctrl.preflight import (
    AutopilotSeen,
    HealthSeen,
    NavSeen,
    PreflightInputs,
    SensorSeen,
    evaluate,
    overall,
)
from shared import keys
from shared.mesh.bridge import LivelinessWatch
from shared.mesh.codec import encode
from shared.mesh.runtime import ServiceRuntime
from shared.messages import CountBatch, Health, Mission, Preflight, SensorInfo
from shared.mission import MissionWatch

log = logging.getLogger(__name__)

PROBE_PERIOD_S = 2.0
COUNTS_WINDOW_NS = 5_000_000_000
DEFAULT_EXPECTED_SERVICES = ("sensor-czt", "sensor-clyc", "fusion")
"""The onboard services of a standard drone besides the agent itself (`--expect-service`)."""


def cert_days_left(uas: str, now: dt.datetime) -> tuple[float | None, str]:
    """Days until the drone's certificate expires, or None with why (plain mesh, unreadable)."""
    from cryptography import x509

    from shared.mesh.secure import env_identity
    from shared.pki import Identity, PkiError

    try:
        found = env_identity(os.environ, uas=uas)
    except PkiError as error:
        return None, f"bad PKI identity: {error}"
    if found is None:
        return None, "plain mesh: no certificate"
    path = Identity(*found).cert_path
    try:
        cert = x509.load_pem_x509_certificate(path.read_bytes())
    except (OSError, ValueError) as error:
        return None, f"cannot read {path}: {error}"
    return (cert.not_valid_after_utc - now).total_seconds() / 86400.0, ""


def free_disk(store_path: Path) -> tuple[Path, int | None, str]:
    """(directory examined, free bytes or None, why not): the store's directory, or its nearest
    ancestor this process may examine (a sandboxed agent may not enter fusion's StateDirectory;
    the ancestor is on the same file system unless a mount lies between)."""
    wanted = store_path.parent if str(store_path.parent) else Path(".")
    error: OSError | None = None
    for directory in (wanted, *wanted.parents):
        try:
            return directory, shutil.disk_usage(directory).free, ""
        except OSError as failed:
            error = error or failed
    reason = error.strerror if error is not None and error.strerror else str(error)
    return wanted, None, f"cannot examine {wanted}: {reason}"


class PreflightProbe:
    """Everything the checks need, kept current from the mesh; answers the queryable."""

    def __init__(
        self,
        rt: ServiceRuntime,
        fleet: str,
        uas: str,
        link: AutopilotLink,
        watch: MissionWatch,
        *,
        expected_services: tuple[str, ...],
        store_path: Path,
        home: Callable[[], tuple[float, float] | None],
        flying: Callable[[], bool],
    ) -> None:
        self.rt, self.fleet, self.uas = rt, fleet, uas
        self.link, self.watch = link, watch
        self.expected_services = expected_services
        self.store_path = store_path
        self.home, self.flying = home, flying
        self.services_up: set[str] = set()
        self.health: dict[str, HealthSeen] = {}
        self.sensors: dict[str, bool | None] = {}
        """Plugged sensors → calibrated (None until their info answered)."""
        self.counts: dict[str, deque[tuple[int, CountBatch]]] = {}
        self.rtt: tuple[float, int] | None = None
        """(round trip s, companion time ns of the answer) of the last ground probe."""
        self.seq = 0

    def now_ns(self) -> int:
        return self.link.clock.time_ns()

    async def run(self) -> None:
        rt = self.rt
        f, u = self.fleet, self.uas
        services = rt.watch_liveliness(keys.service_token(f, u, keys.ANY))
        sensors = rt.watch_liveliness(keys.sensor_token(f, u, keys.ANY))
        health = rt.subscribe(keys.health(f, u), Health)
        counts = rt.subscribe(keys.sensor_counts(f, u, keys.ANY), CountBatch, maxsize=1024)
        rt.queryable(keys.preflight(f, u), self._answer)
        async with asyncio.TaskGroup() as group:
            group.create_task(self._tokens(services, self.services_up))
            group.create_task(self._sensor_tokens(sensors))
            group.create_task(self._health(health))
            group.create_task(self._counts(counts))
            group.create_task(self._probe())

    async def _tokens(self, watch: LivelinessWatch, into: set[str]) -> None:
        async for change in watch:
            name = keys.parse_key(change.key).service
            (into.add if change.alive else into.discard)(name)

    async def _sensor_tokens(self, watch: LivelinessWatch) -> None:
        async for change in watch:
            sensor = keys.parse_key(change.key).sensor
            if change.alive:
                self.sensors.setdefault(sensor, None)
            else:
                self.sensors.pop(sensor, None)
                self.counts.pop(sensor, None)

    async def _health(self, subscription) -> None:
        async for received in subscription:
            m = received.message
            if m.uas_id == self.uas:
                self.health[m.service] = HealthSeen(m.status, m.detail, self.now_ns())

    async def _counts(self, subscription) -> None:
        async for received in subscription:
            batch = received.message
            if batch.sensor_id not in self.sensors:
                continue
            held = self.counts.setdefault(batch.sensor_id, deque(maxlen=512))
            now = self.now_ns()
            held.append((now, batch))
            while held and now - held[0][0] > COUNTS_WINDOW_NS:
                held.popleft()

    async def _probe(self) -> None:
        """Every PROBE_PERIOD_S: the ground round trip, and unknown sensor calibrations."""
        while True:
            t0 = time.monotonic()
            replies = await self.rt.get(keys.mission(self.fleet), Mission, timeout_s=1.0)
            if replies:
                self.rtt = (time.monotonic() - t0, self.now_ns())
            for sensor, calibrated in list(self.sensors.items()):
                if calibrated is not None:
                    continue
                info = await self.rt.get(
                    keys.sensor_info(self.fleet, self.uas, sensor), SensorInfo, timeout_s=1.0
                )
                if info and sensor in self.sensors:
                    self.sensors[sensor] = bool(info[0].message.energy_cal_keV)
            await asyncio.sleep(PROBE_PERIOD_S)

    # --- the answer --------------------------------------------------------------------------

    def inputs(self) -> PreflightInputs:
        """A snapshot of what the drone sees now, for the pure checks."""
        now = self.now_ns()
        link, st = self.link, self.link.source.state
        offset_ns, offset_unc_ns = link.source.decoder.clock()
        fix = link.source.decoder.last_fix
        nav = None
        if fix is not None:
            nav = NavSeen(fix.fix, fix.h_acc_m, fix.t_ns - offset_ns, fix.east_m, fix.north_m)
        sensors = {}
        for sensor, calibrated in self.sensors.items():
            recent = [b for t, b in self.counts.get(sensor, ()) if now - t <= COUNTS_WINDOW_NS]
            sensors[sensor] = SensorSeen(
                sensor,
                calibrated,
                counts=sum(b.gross_counts for b in recent),
                live_time_s=sum(b.live_time_s for b in recent),
                real_time_s=sum(b.duration_ns for b in recent) * 1e-9,
            )
        days, cert_note = cert_days_left(self.uas, dt.datetime.now(dt.UTC))
        store_dir, free, disk_note = free_disk(self.store_path)
        mission = self.watch.mission
        kinds = [
            s.removeprefix("sensor-") for s in self.expected_services if s.startswith("sensor-")
        ]
        return PreflightInputs(
            now_ns=now,
            expected_services=self.expected_services,
            services_up=frozenset(self.services_up),
            health=dict(self.health),
            expected_sensor_kinds=kinds,
            sensors=sensors,
            nav=nav,
            clock_offset_ns=offset_ns,
            clock_offset_unc_ns=offset_unc_ns,
            autopilot=AutopilotSeen(
                heartbeat_ns=st.heartbeat_ns,
                mode=st.mode,
                armed=st.armed,
                battery_fraction=st.battery_fraction,
                battery_v=st.battery_v,
                flying=self.flying(),
            ),
            home_enu_m=self.home(),
            geofence=mission.geofence if mission else None,
            battery_reserve_fraction=mission.battery_reserve_fraction if mission else 0.2,
            cert_days_left=days,
            free_disk_bytes=free,
            ground_rtt_s=self.rtt[0] if self.rtt else None,
            ground_rtt_age_s=(now - self.rtt[1]) * 1e-9 if self.rtt else None,
            disk_path=str(store_dir),
            notes={k: v for k, v in (("certificate", cert_note), ("disk", disk_note)) if v},
        )

    def preflight(self) -> Preflight:
        checks = evaluate(self.inputs())
        self.seq += 1
        return Preflight(
            t_ns=max(0, self.link.fleet_now_ns()),
            seq=self.seq,
            uas_id=self.uas,
            verdict=overall(checks),
            checks=checks,
        )

    async def _answer(self, query: zenoh.Query) -> None:
        message = self.preflight()
        query.reply(keys.preflight(self.fleet, self.uas), encode(message))
        self.rt.count("preflight_answers")
