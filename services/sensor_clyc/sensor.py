"""The eMorpho as a hot-swap `SensorDriver`: wiring between the reader thread and the mesh.

A plug session starts the `Acquisition` thread on the device node, announces the unit once the
thread has identified it, and then, per chunk from the thread: decode and classify
(`ClycPipeline.add_chunk`: on the loop for the 0–2 buffers of a window at field rates, in a
worker thread for larger chunks, numpy work that would stall the loop for milliseconds),
publish the count window, and at the end of every spectrum period the cumulative spectrum, the
PSD state and the peak analysis of the sliding window (`shared.spectra.analyze`, CLYC preset,
also in a worker thread). Each step is awaited before the next, so the pipeline never runs in
two threads at once.

A device failure (unplug, timeout, rejected reply) ends the session: it is logged, counted
(`clyc_device_errors`), and the framework withdraws the token. Every corrupt buffer and event
is counted by kind (`clyc_bad_count_buffers`, `clyc_zero_energy_events`, …) in health.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass
from pathlib import Path

from services.sensor_clyc.acquisition import (
    DEFAULT_TIMEOUT_S,
    Acquisition,
    Chunk,
    Ended,
    Item,
    Opened,
)
from services.sensor_clyc.pipeline import (
    ClycPipeline,
    PipelineConfig,
    WindowResult,
    psd_health,
    sensor_info,
)
from services.sensor_clyc.recorder import ListModeRecorder
from shared.device_events import DeviceEvent
from shared.devices.emorpho.protocol import USB_PID, USB_VID
from shared.ids import sensor_id as make_sensor_id
from shared.messages import HealthStatus
from shared.plug_sessions import Plug
from shared.spectra import Analysis, analyze
from shared.spectra import Spectrum as AnalysisSpectrum

log = logging.getLogger(__name__)

JOIN_PREVIOUS_S = 2.0
"""How long a new session on a device node waits for the previous session's thread to let go."""
INLINE_BUFFERS = 2
"""Chunks of at most this many buffers are decoded on the event loop, larger ones in a worker.

Why: at field rates a window holds 0–1 buffers and `add_chunk` takes ~0.2 ms (a PSD
re-estimate, rarer and rarer, ~3 ms), while a worker thread's hand-off costs two thread
wake-ups (~75 µs each on this machine) and, the GIL being shared, buys the loop nothing for
such short numpy work. Large chunks (high rates: milliseconds of decoding) still go to a
worker, so the loop's lag stays low."""


@dataclass(frozen=True, slots=True)
class ClycServiceConfig:
    """What `radswarm sensor clyc` configures for every plug session."""

    pipeline: PipelineConfig
    record_path: Path | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S


class EmorphoSensor:
    """Serves every Bridgeport eMorpho (VID 0x1FA4, PID 0x6001) that appears as a tty."""

    kind = "clyc"

    def __init__(self, config: ClycServiceConfig) -> None:
        self.config = config
        self._threads: dict[str, threading.Thread] = {}
        self._recording: str | None = None
        """Device node whose session owns the capture file (one writer at a time)."""
        self._pipelines: dict[str, ClycPipeline] = {}
        """Device node → the data path of its live session (read by the health check)."""
        self._health_registered = False

    def accepts(self, event: DeviceEvent) -> bool:
        return event.subsystem == "tty" and event.matches(USB_VID, USB_PID)

    def health(self) -> tuple[HealthStatus, str]:
        """Degraded while a plugged unit's n/γ separation is poor (see `psd_health`)."""
        problems = [
            problem
            for pipeline in list(self._pipelines.values())
            if (problem := psd_health(pipeline.sensor_id, pipeline.stream.estimate))
        ]
        return ("degraded", "; ".join(problems)) if problems else ("ok", "")

    async def serve(self, plug: Plug) -> None:
        devnode = plug.event.devnode
        if not self._health_registered:
            plug.runtime.add_health_check(self.health)
            self._health_registered = True
        previous = self._threads.get(devnode)
        if previous is not None and previous.is_alive():
            await asyncio.to_thread(previous.join, JOIN_PREVIOUS_S)
        loop = asyncio.get_running_loop()
        items: asyncio.Queue[Item] = asyncio.Queue()

        def post(item: Item) -> None:
            loop.call_soon_threadsafe(items.put_nowait, item)

        acquisition = Acquisition(
            devnode,
            self.config.pipeline.window_s,
            post,
            recorder=self._claim_recorder(devnode),
            timeout_s=self.config.timeout_s,
        )
        self._threads[devnode] = acquisition.thread
        acquisition.start()
        try:
            await self._stream(plug, items)
        finally:
            acquisition.stop()
            self._pipelines.pop(devnode, None)
            if self._recording == devnode:
                self._recording = None

    def _claim_recorder(self, devnode: str) -> ListModeRecorder | None:
        path = self.config.record_path
        if path is None:
            return None
        if self._recording is not None:
            log.warning(
                "already recording another eMorpho; this one is not recorded",
                extra={"fields": {"devnode": devnode, "recording": self._recording}},
            )
            return None
        try:
            recorder = ListModeRecorder(path, append=True)
        except OSError as error:  # streaming matters more than the capture: go on without it
            log.warning(
                "cannot open the capture; not recording",
                extra={"fields": {"path": str(path), "reason": str(error)}},
            )
            return None
        self._recording = devnode
        return recorder

    async def _stream(self, plug: Plug, items: asyncio.Queue[Item]) -> None:
        first = await items.get()
        if isinstance(first, Ended):
            self._ended(plug, first)
            return
        if not isinstance(first, Opened):
            raise RuntimeError(f"acquisition sent {type(first).__name__} before Opened")
        pipeline = self._announce(plug, first)
        self._pipelines[plug.event.devnode] = pipeline
        while True:
            item = await items.get()
            if isinstance(item, Ended):
                self._ended(plug, item)
                return
            if not isinstance(item, Chunk):
                raise RuntimeError(f"acquisition sent a second {type(item).__name__}")
            await self._chunk(plug, pipeline, item)

    def _announce(self, plug: Plug, opened: Opened) -> ClycPipeline:
        info = opened.info
        sid = make_sensor_id("clyc", info.serial or plug.event.serial)
        pipeline_config = self.config.pipeline
        plug.announce(
            sensor_info(
                info,
                uas_id=plug.uas,
                sensor_id=sid,
                model=plug.event.model,
                devnode=plug.event.devnode,
                t_ns=opened.t_ns,
                kev_per_bin=pipeline_config.kev_per_bin,
            )
        )
        return ClycPipeline(
            pipeline_config,
            uas_id=plug.uas,
            sensor_id=sid,
            device_gain_keV_per_bin=info.gain_keV_per_bin,
            baseline=opened.baseline,
            t0_ns=opened.t_ns,
        )

    async def _chunk(self, plug: Plug, pipeline: ClycPipeline, chunk: Chunk) -> None:
        rt = plug.runtime
        if chunk.buffers:
            plug.data_arrived()
        if chunk.backlog:
            rt.count("clyc_reader_behind")
        if chunk.record_error:
            rt.count("clyc_record_errors")
            log.warning("recording stopped", extra={"fields": {"reason": chunk.record_error}})
        if len(chunk.buffers) <= INLINE_BUFFERS:
            result = pipeline.add_chunk(chunk.buffers, chunk.stats, chunk.t_ns)
        else:
            result = await asyncio.to_thread(
                pipeline.add_chunk, chunk.buffers, chunk.stats, chunk.t_ns
            )
        self._count_decoding(plug, result)
        counts, spectra, psd, peaks = plug.counts, plug.spectra, plug.psd, plug.peaks
        if counts is None or spectra is None or psd is None or peaks is None:
            raise RuntimeError("chunk before the sensor was announced")
        if result.window is not None:
            batch = pipeline.count_batch(result, counts.next_seq())
            if batch is not None:
                counts.put(batch)
        if not result.period_closed:
            return
        plug.publish_spectrum(pipeline.spectrum(spectra.next_seq()))
        psd.put(pipeline.psd_summary(chunk.t_ns, psd.next_seq()))
        analysed = pipeline.peaks_input()
        if analysed is None:
            return
        try:
            analysis = await asyncio.to_thread(_analyze, analysed)
        except Exception as error:  # the analysis failing must not end the sensor's stream
            rt.count("clyc_peak_analysis_errors")
            log.warning(
                "peak analysis failed; no peaks this period",
                extra={"fields": {"reason": f"{type(error).__name__}: {error}"}},
            )
            return
        peaks.put(pipeline.peak_report(analysed, analysis, peaks.next_seq()))

    @staticmethod
    def _count_decoding(plug: Plug, result: WindowResult) -> None:
        rt, d = plug.runtime, result.decoded
        if d.buffers:
            rt.count("clyc_buffers", d.buffers)
            rt.count("clyc_events", d.events)
        for kind, n in d.error_dict().items():
            if n:
                rt.count(f"clyc_{kind}", n)
                rt.count("clyc_decode_errors", n)

    @staticmethod
    def _ended(plug: Plug, ended: Ended) -> None:
        if not ended.error:
            return
        plug.runtime.count("clyc_device_errors" if ended.device_error else "clyc_session_failures")
        log.warning(
            "eMorpho session ended",
            extra={"fields": {"devnode": plug.event.devnode, "reason": ended.error}},
        )


def _analyze(spectrum: AnalysisSpectrum) -> Analysis:
    return analyze(spectrum, "clyc")
