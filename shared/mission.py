"""Mission parameters: the TOML file an operator writes, and how services obtain the mission.

The ground station owns the mission: it puts `rs/{f}/mission` and answers queries on it. Every
service that needs it (fusion for the datum, the agent for altitude, geofence and abort action,
the brain for mode and contour level) calls `MissionWatch.current()` — a query at start, then
the put stream for changes — and waits until one is known.

In the secure profile the ground station signs every mission it serves (`MissionServer` with a
`SigningKey`) and every watcher given a `TrustStore` accepts only missions signed by a ground
identity (`shared.signing`); in both profiles a mission stamped further ahead of the watcher's
clock than `MAX_FUTURE_NS` is refused, so a forged far-future `t_ns` cannot pin the fleet to
one mission (missions are ordered by `t_ns`).
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

import msgspec
import zenoh

from shared import keys
from shared.config import ConfigError, load_config
from shared.mesh.codec import encode
from shared.mesh.runtime import ServiceRuntime
from shared.messages import AbortAction, Geofence, Mission, MissionMode
from shared.signing import SigningKey, TrustStore, sign
from shared.swarm.survey import SurveyError, check_in_fence

log = logging.getLogger(__name__)

QUERY_RETRY_S = 0.5
MAX_FUTURE_NS = 5_000_000_000
"""A mission's `t_ns` may lead the watcher's clock by this much (clocks are GNSS-disciplined)."""


class MissionFile(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """`mission.toml`: the `Mission` message without its header (see `shared.messages`)."""

    fleet_id: str
    mission_id: str
    mode: MissionMode
    datum_lat_deg: float
    datum_lon_deg: float
    datum_alt_m: float
    altitude_m: float
    geofence: Geofence
    contour_cps: float = 0.0
    roi: str = "gross"
    radius_m: float = 2.0
    max_speed_mps: float = 2.0
    max_accel_mps2: float = 2.0
    spin_min_radps: float = 0.05
    spin_max_radps: float = 0.3
    start_east_m: float = 0.0
    start_north_m: float = 0.0
    on_abort: AbortAction = "land"
    battery_reserve_fraction: float = 0.2
    area_min_m: tuple[float, float] = (0.0, 0.0)
    area_max_m: tuple[float, float] = (0.0, 0.0)
    line_spacing_m: float = 0.0
    refine_east_m: float = 0.0
    refine_north_m: float = 0.0
    refine_radius_m: float = 0.0
    refine_channel: str = ""

    def to_message(self, t_ns: int, seq: int) -> Mission:
        """The validated `Mission` message (ranges checked by decoding, as on the wire)."""
        fields = msgspec.to_builtins(self)
        try:
            mission = msgspec.convert(
                {"schema": "mission", "t_ns": t_ns, "seq": seq, **fields}, Mission
            )
        except msgspec.ValidationError as error:
            raise ConfigError(f"mission: {error}") from error
        if mission.mode == "survey":  # the agents clamp slots into the fence: never reached
            fence = mission.geofence
            try:
                check_in_fence(
                    mission.area_min_m, mission.area_max_m,
                    (fence.min_east_m, fence.min_north_m), (fence.max_east_m, fence.max_north_m),
                )  # fmt: skip
            except SurveyError as error:
                raise ConfigError(f"mission: {error}") from error
        return mission


def load_mission(path: str | Path, overrides: tuple[str, ...] = ()) -> Mission:
    """Read `mission.toml` into a validated `Mission` (errors name the file and field)."""
    mission_file = load_config(MissionFile, path, overrides)
    try:
        return mission_file.to_message(time.time_ns(), 0)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from error


def write_mission(path: str | Path, mission: Mission) -> None:
    """Write a `Mission` as `mission.toml` (for the demo and for operators to edit)."""
    data = msgspec.to_builtins(mission)
    for header in ("schema", "version", "t_ns", "seq", "recalled", "issued_by", "signer", "sig"):
        data.pop(header, None)
    fence = data.pop("geofence")
    lines = [f"{name} = {_toml(value)}" for name, value in data.items()]
    lines.append("\n[geofence]")
    lines += [f"{name} = {_toml(value)}" for name, value in fence.items()]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _toml(value: object) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


class MissionServer:
    """The ground side: puts the mission and answers `rs/{f}/mission` queries."""

    def __init__(
        self, runtime: ServiceRuntime, mission: Mission, key: SigningKey | None = None
    ) -> None:
        self.runtime = runtime
        self.key = key
        self.mission = self._signed(mission)
        self._publisher = runtime.publisher(keys.mission(mission.fleet_id), Mission)
        runtime.queryable(keys.mission(mission.fleet_id), self._answer)

    async def _answer(self, query: zenoh.Query) -> None:
        query.reply(keys.mission(self.mission.fleet_id), encode(self.mission))

    def put(self, mission: Mission | None = None) -> None:
        """Publish the (new) mission; services following it switch at once."""
        if mission is not None:
            self.mission = self._signed(mission)
        self._publisher.put(self.mission)

    def _signed(self, mission: Mission) -> Mission:
        return mission if self.key is None else sign(mission, self.key)


class MissionWatch:
    """The service side: the current mission, from a query and then the put stream."""

    def __init__(
        self, runtime: ServiceRuntime, fleet: str, trust: TrustStore | None = None
    ) -> None:
        self.runtime = runtime
        self.fleet = fleet
        self.trust = trust
        self.mission: Mission | None = None
        self._changed = asyncio.Event()
        self._updates = runtime.subscribe(keys.mission(fleet), Mission)

    async def current(self) -> Mission:
        """The mission, waiting (and re-querying) until the ground station serves one."""
        while self.mission is None:
            replies = await self.runtime.get(keys.mission(self.fleet), Mission, timeout_s=1.0)
            for reply in sorted(replies, key=lambda r: r.message.t_ns, reverse=True):
                if self._accept(reply.message, reply.payload):
                    break  # the newest authentic one
            if self.mission is not None:
                break
            try:
                received = await self._updates.get(timeout_s=QUERY_RETRY_S)
                self._accept(received.message, received.payload)
            except TimeoutError:
                continue
        return self.mission

    async def follow(self) -> None:
        """Apply mission updates as they are put (run as a task for the service's lifetime)."""
        async for received in self._updates:
            self._accept(received.message, received.payload)

    def _accept(self, mission: Mission, payload: bytes = b"") -> bool:
        """Adopt `mission` if it is for this fleet, authentic and not older than the current
        one; every refusal is counted (`mission_rejected_*`) and logged. True if adopted."""
        if mission.fleet_id != self.fleet:
            self.runtime.count("mission_wrong_fleet")
            log.warning(
                "mission for another fleet ignored", extra={"fields": {"fleet": mission.fleet_id}}
            )
            return False
        now_ns = time.time_ns()
        reason = None
        if self.trust is not None:
            reason = self.trust.verify(mission, payload, now_ns)
        if reason is None and mission.t_ns > now_ns + MAX_FUTURE_NS:
            reason = "future"
        if reason is not None:
            self.runtime.count(f"mission_rejected_{reason}")
            log.warning(
                "mission refused",
                extra={
                    "fields": {"reason": reason, "signer": mission.signer, "t_ns": mission.t_ns}
                },
            )
            return False
        if self.mission is None or mission.t_ns >= self.mission.t_ns:
            self.mission = mission
            self._changed.set()
            log.info(
                "mission",
                extra={"fields": {"mission_id": mission.mission_id, "mode": mission.mode}},
            )
            return True
        return False

    async def changed(self) -> Mission:
        """Wait for the next mission change."""
        self._changed.clear()
        await self._changed.wait()
        assert self.mission is not None
        return self.mission
