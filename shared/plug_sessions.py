"""The hot-swap sensor framework shared by both sensor services ("plug and play").

Sensors are swapped in the field (Barzilov et al. §2.3).

A sensor service runs all the time. When its device appears (a `DeviceEvent` from udev or from
the emulator's device directory) the framework starts a *plug session*: the driver opens the
device and announces what it is; the framework then declares the liveliness token
`rs/{f}/uas/{u}/sensor/{kind}-{serial}`, the `info` queryable and the stream publishers, and the
driver streams. When the device disappears (a `remove` event, or a read that fails) the session
ends and everything is withdrawn at once — the token first, so that the mesh sees the unplug
within milliseconds. Replugging the same or another unit starts a new session: no restart, no
configuration. A driver error ends only its own session; it is counted and logged, and if the
device is still plugged it is opened again after a back-off.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass, field
from typing import Protocol

import zenoh

from shared import keys
from shared.device_events import DeviceEvent, HotplugSource
from shared.lifecycle import task_group
from shared.mesh.bridge import TypedPublisher
from shared.mesh.codec import encode
from shared.mesh.runtime import ServiceRuntime
from shared.messages import CountBatch, HealthStatus, PeakReport, PsdSummary, SensorInfo, Spectrum

log = logging.getLogger(__name__)

STALE_AFTER_S = 5.0
REOPEN_FIRST_S = 1.0
REOPEN_MAX_S = 30.0


class Plug:
    """One plugged sensor on the mesh: its token, `info` queryable and stream publishers.

    Created by the framework for a plug session; the driver calls `announce` once it knows the
    unit's identity, then publishes through `counts`, `spectrum`, `peaks` and `psd`.
    """

    def __init__(self, runtime: ServiceRuntime, fleet: str, uas: str, event: DeviceEvent) -> None:
        self.runtime = runtime
        self.fleet = fleet
        self.uas = uas
        self.event = event
        self.info: SensorInfo | None = None
        self.latest_spectrum: Spectrum | None = None
        self.last_data_monotonic = time.monotonic()
        self._publishers: list[TypedPublisher] = []
        self._queryables: list[zenoh.Queryable] = []
        self._token_key = ""
        self.counts: TypedPublisher[CountBatch] | None = None
        self.spectra: TypedPublisher[Spectrum] | None = None
        self.peaks: TypedPublisher[PeakReport] | None = None
        self.psd: TypedPublisher[PsdSummary] | None = None

    @property
    def sensor_id(self) -> str:
        if self.info is None:
            raise RuntimeError("sensor not announced yet")
        return self.info.sensor_id

    def announce(self, info: SensorInfo) -> None:
        """Declare the sensor on the mesh: publishers and queryables first, then the token, so
        that whoever reacts to the token finds the streams already there."""
        if self.info is not None:
            raise RuntimeError("a plug session announces its sensor once")
        self.info = info
        sid = info.sensor_id
        rt, f, u = self.runtime, self.fleet, self.uas
        self.counts = self._publisher(keys.sensor_counts(f, u, sid), CountBatch)
        self.spectra = self._publisher(keys.sensor_spectrum(f, u, sid), Spectrum)
        self.peaks = self._publisher(keys.sensor_peaks(f, u, sid), PeakReport)
        self.psd = self._publisher(keys.sensor_psd(f, u, sid), PsdSummary)
        self._queryables.append(
            rt.session.declare_queryable(keys.sensor_info(f, u, sid), self._on_info)
        )
        self._queryables.append(
            rt.session.declare_queryable(keys.sensor_spectrum(f, u, sid), self._on_spectrum)
        )
        self._token_key = keys.sensor_token(f, u, sid)
        rt.declare_token(self._token_key)
        rt.count("sensor_plugs")
        log.info(
            "sensor plugged",
            extra={"fields": {"sensor": sid, "devnode": self.event.devnode, "model": info.model}},
        )

    def _publisher(self, key: str, message_type: type) -> TypedPublisher:
        publisher = TypedPublisher(self.runtime.session, key, message_type)
        self._publishers.append(publisher)
        return publisher

    def _on_info(self, query: zenoh.Query) -> None:
        """Zenoh thread: the info is immutable for the session, so answer right here."""
        if self.info is not None:
            query.reply(str(query.key_expr), encode(self.info))
        query.drop()

    def _on_spectrum(self, query: zenoh.Query) -> None:
        """Zenoh thread: answer with the latest published spectrum (an immutable message)."""
        spectrum = self.latest_spectrum
        if spectrum is not None:
            query.reply(str(query.key_expr), encode(spectrum))
        query.drop()

    def publish_spectrum(self, spectrum: Spectrum) -> None:
        """Publish a spectrum and keep it as the answer of the spectrum queryable."""
        if self.spectra is None:
            raise RuntimeError("announce the sensor before publishing")
        self.latest_spectrum = spectrum
        self.spectra.put(spectrum)

    def data_arrived(self) -> None:
        """Mark that the device delivered data (feeds the staleness health check)."""
        self.last_data_monotonic = time.monotonic()

    def withdraw(self) -> None:
        """Undeclare the token first (the unplug must be seen fast), then everything else."""
        if self._token_key:
            self.runtime.undeclare_token(self._token_key)
            self._token_key = ""
        for queryable in self._queryables:
            queryable.undeclare()
        for publisher in self._publishers:
            publisher.undeclare()
        self._queryables.clear()
        self._publishers.clear()
        if self.info is not None:
            log.info("sensor withdrawn", extra={"fields": {"sensor": self.info.sensor_id}})


class SensorDriver(Protocol):
    """What a sensor service plugs into the framework."""

    kind: str

    def accepts(self, event: DeviceEvent) -> bool:
        """True if this device is one this driver serves (vendor/product/serial match)."""
        ...

    async def serve(self, plug: Plug) -> None:
        """Open `plug.event.devnode`, `plug.announce(...)`, stream until the device is gone.

        Returning or raising ends the session; blocking device I/O belongs in threads.
        """
        ...


@dataclass
class HotSwap:
    """Runs plug sessions for every matching device the source reports."""

    runtime: ServiceRuntime
    fleet: str
    uas: str
    source: HotplugSource
    driver: SensorDriver
    sessions: dict[str, asyncio.Task[None]] = field(default_factory=dict)
    plugs: dict[str, Plug] = field(default_factory=dict)
    present: dict[str, DeviceEvent] = field(default_factory=dict)
    """Devices the source says are plugged (a session may have ended while one stays)."""
    _reopen_delay_s: dict[str, float] = field(default_factory=dict)
    _reopens: set[asyncio.Task[None]] = field(default_factory=set)
    _group: asyncio.TaskGroup | None = None
    """The TaskGroup of `run`, owner of every session and reopen task."""

    async def run(self) -> None:
        """Follow device events forever; each plug session runs as its own task (in one
        TaskGroup: a session's errors end that session only, see `_session`)."""
        self.runtime.add_health_check(self.health)
        async with task_group() as group:
            self._group = group
            try:
                async for event in self.source.events():
                    if not self.driver.accepts(event):
                        continue
                    device = event.key or event.devnode
                    if event.action == "add":
                        self.present[device] = event
                        self._reopen_delay_s.pop(device, None)
                        if device not in self.sessions:
                            self._start(device, event)
                    elif event.action == "remove":
                        self.present.pop(device, None)
                        await self._stop(device)
            finally:
                self._group = None
                for task in list(self._reopens):
                    task.cancel()
                for device in list(self.sessions):
                    await self._stop(device)

    def _start(self, device: str, event: DeviceEvent) -> None:
        plug = Plug(self.runtime, self.fleet, self.uas, event)
        self.plugs[device] = plug
        assert self._group is not None, "HotSwap._start outside run()"
        task = self._group.create_task(self._session(device, plug), name=f"plug:{device}")
        self.sessions[device] = task

    async def _stop(self, device: str) -> None:
        task = self.sessions.get(device)
        if task is None:
            return
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    async def _session(self, device: str, plug: Plug) -> None:
        try:
            await self.driver.serve(plug)
            log.info("device stream ended", extra={"fields": {"devnode": plug.event.devnode}})
        except asyncio.CancelledError:
            raise
        except Exception as error:  # a driver failure ends this session only, never the service
            self.runtime.count("sensor_session_errors")
            log.warning(
                "sensor session ended by an error",
                extra={"fields": {"devnode": plug.event.devnode, "reason": repr(error)}},
            )
        finally:
            plug.withdraw()
            self.sessions.pop(device, None)
            self.plugs.pop(device, None)
            if device in self.present and not asyncio.current_task().cancelling():
                self._schedule_reopen(device)

    def _schedule_reopen(self, device: str) -> None:
        """The session ended but the device is still plugged (a read timed out, the unit
        reset): open it again after a back-off (1 s, doubling to 30 s), counted."""
        delay = self._reopen_delay_s.get(device, REOPEN_FIRST_S)
        self._reopen_delay_s[device] = min(delay * 2, REOPEN_MAX_S)

        async def reopen() -> None:
            await asyncio.sleep(delay)
            event = self.present.get(device)
            if event is not None and device not in self.sessions:
                self.runtime.count("sensor_reopens")
                log.info("reopening a device still plugged", extra={"fields": {"device": device}})
                self._start(device, event)

        if self._group is None:
            return  # shutting down: nothing is reopened
        task = self._group.create_task(reopen(), name=f"reopen:{device}")
        self._reopens.add(task)
        task.add_done_callback(self._reopens.discard)

    def health(self) -> tuple[HealthStatus, str]:
        """ok while every plugged sensor delivers data; degraded when one has gone quiet."""
        now = time.monotonic()
        if not self.plugs:
            return "ok", f"waiting for a {self.driver.kind} device"
        stale = [
            plug.info.sensor_id if plug.info else plug.event.devnode
            for plug in self.plugs.values()
            if now - plug.last_data_monotonic > STALE_AFTER_S
        ]
        if stale:
            return "degraded", f"no data for {STALE_AFTER_S:.0f} s from {', '.join(stale)}"
        return "ok", f"{len(self.plugs)} {self.driver.kind} sensor(s) streaming"
