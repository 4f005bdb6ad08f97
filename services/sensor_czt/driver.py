"""The GR1 `SensorDriver` for the hot-swap framework: one plug session per plugged unit.

`serve(plug)` opens the device and reads its settings in worker threads (control requests are
synchronous ioctls or socket round trips), announces the unit, then runs two tasks on the
event loop until the device is gone:

- the reader: a `loop.add_reader` callback that reads every pending report as soon as the
  device has one (hidraw keeps only 64), stamps the read with the host time and stages the
  raw bytes. Decoding waits until the window of the staged reads is over (the first read in a
  later window, or the ticker): then the window's reports are decoded in one numpy call and
  added to the `Accumulator` at once, and every closed window goes to `plug.counts`. The
  counts are the same as decoding read by read (events are binned by their read's time, and
  all staged reads share a window), but numpy's fixed cost is paid once per window instead
  of once per read (a read holds one or two reports at field rates), and a read costs no
  task switch. Every rejected report or slot is counted in health (`czt_<reason>`);
- the ticker: closes windows on time when no events come (an empty window is a measurement,
  too), publishes the spectrum every `period_windows` windows, and hands closed periods to the
  `PeakAnalyzer` in a worker thread. The reader never waits for the analysis.

`DeviceGone` ends the session normally (the framework withdraws the token); any other error
ends it with an error the framework counts.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from services.sensor_czt.accumulator import (
    DEFAULT_ROI_LINES_KEV,
    Accumulator,
    rois_around,
)
from services.sensor_czt.gr1 import (
    GR1,
    NOMINAL_ENERGY_CAL_KEV,
    NOMINAL_FWHM_MODEL_KEV,
    DeviceGone,
    GR1Settings,
)
from services.sensor_czt.peaks import Chunk, PeakAnalyzer, WindowAnalysis, peak_report
from services.sensor_czt.roi_set import RoiSet
from shared.device_events import DeviceEvent
from shared.devices.gr1 import protocol as proto
from shared.devices.gr1.hid import ReportError
from shared.lifecycle import task_group
from shared.plug_sessions import Plug

log = logging.getLogger(__name__)

TICK_SLACK_S = 0.002
DOSE_SUMMARY_WINDOWS = 10
"""The health's H*(10) rate averages this many count windows (1 s at 10 Hz)."""
"""The ticker wakes this long after a window's end, so reads stamped before it are in."""
REJECT_REASONS = ("wrong_report_id", "wrong_length", "slot_after_gap", "channel_out_of_range")


@dataclass(frozen=True)
class DriverConfig:
    """What a plug session runs with, derived from the service's `CztConfig` (validated
    there, services/sensor_czt/config.py) or set directly by tests and benches."""

    window_ns: int = 100_000_000
    spectrum_period_ns: int = 5_000_000_000
    peaks_window_s: float = 30.0
    roi_lines_keV: tuple[tuple[str, float], ...] = DEFAULT_ROI_LINES_KEV
    gain: int | None = None
    lld_channel: int | None = None
    serial_glob: str = "*"
    energy_cal_keV: tuple[float, ...] = NOMINAL_ENERGY_CAL_KEV
    fwhm_model_keV: tuple[float, ...] = NOMINAL_FWHM_MODEL_KEV
    max_gain_drift: float = 0.06
    max_gain_unc: float = 0.005

    @property
    def period_windows(self) -> int:
        """Count windows per spectrum period (rounded; at least one)."""
        return max(1, round(self.spectrum_period_ns / self.window_ns))

    @property
    def peak_chunks(self) -> int:
        """Spectrum periods in the peak window (rounded; at least one)."""
        return max(1, round(self.peaks_window_s * 1e9 / self.spectrum_period_ns))


class GR1Driver:
    """Serves every plugged Kromek GR1 / GR1-A whose serial matches the glob."""

    kind = "czt"

    def __init__(
        self,
        config: DriverConfig,
        clock_ns: Callable[[], int] = time.time_ns,
        rois: RoiSet | None = None,
    ) -> None:
        self.config = config
        self.clock_ns = clock_ns
        self.rois = rois if rois is not None else RoiSet(config.roi_lines_keV)
        """The ROI lines every session reports (grown by the service, see `roi_set.py`)."""

    def accepts(self, event: DeviceEvent) -> bool:
        """hidraw nodes with Microchip's vendor id, a GR1 product id and a matching serial."""
        return event.subsystem == "hidraw" and event.matches(
            proto.VENDOR_ID, proto.MODELS, self.config.serial_glob
        )

    async def serve(self, plug: Plug) -> None:
        try:
            gr1 = await _open(plug.event, self.clock_ns)
        except DeviceGone as gone:  # unplugged before it could be opened: a normal end
            _log_gone(plug.event.devnode, gone)
            return
        try:
            settings, refused = await asyncio.to_thread(_configure, gr1, self.config)
            if refused is not None:
                plug.runtime.count("czt_settings_unreadable")
                log.warning(
                    "settings not readable, reporting what was set",
                    extra={"fields": {"devnode": plug.event.devnode, "reason": str(refused)}},
                )
            now = self.clock_ns()
            plug.announce(
                settings.sensor_info(
                    uas_id=plug.uas,
                    t_ns=now,
                    seq=0,
                    device_path=plug.event.devnode,
                    plugged_t_ns=now,
                    energy_cal_keV=self.config.energy_cal_keV,
                    fwhm_model_keV=self.config.fwhm_model_keV,
                )
            )
            # Reports buffered while configuring predate the first window: drop them, counted.
            early, _ = gr1.read_events()
            plug.runtime.count("czt_events_before_start", early.counters.events)
            await _Session(plug, gr1, self.config, self.clock_ns, self.rois).run()
        except DeviceGone as gone:  # unplugged while configuring: a normal end
            _log_gone(plug.event.devnode, gone)
        finally:
            gr1.close()


def _log_gone(devnode: str, gone: DeviceGone) -> None:
    log.info("device gone", extra={"fields": {"devnode": devnode, "reason": str(gone)}})


async def _open(event: DeviceEvent, clock_ns: Callable[[], int]) -> GR1:
    """`GR1.open` in a thread; a device opened after the session was cancelled is closed."""
    opening = asyncio.ensure_future(
        asyncio.to_thread(
            GR1.open,
            event.devnode,
            usb_serial=event.serial,
            usb_bcd_device=event.bcd_device,
            clock_ns=clock_ns,
        )
    )
    try:
        return await asyncio.shield(opening)
    except asyncio.CancelledError:
        opening.add_done_callback(_close_if_opened)
        raise


def _close_if_opened(opening: asyncio.Future[GR1]) -> None:
    if not opening.cancelled() and opening.exception() is None:
        opening.result().close()


def _configure(gr1: GR1, config: DriverConfig) -> tuple[GR1Settings, ReportError | None]:
    """Apply --gain/--lld, then read the settings back (worker thread, no shared state).

    The SDK's Linux path cannot read gain, bias or LLD back; if this unit refuses, the serial
    and firmware still come from USB and the settings we set (or 0 = unknown) are reported,
    together with the refusal.
    """
    if config.gain is not None:
        gr1.set_gain(config.gain)
    if config.lld_channel is not None:
        gr1.set_lld(config.lld_channel)
    try:
        return gr1.read_settings(), None
    except ReportError as error:
        if not gr1.usb_serial:
            raise
        bcd = gr1.usb_bcd_device
        settings = GR1Settings(
            model=gr1.model,
            serial=gr1.usb_serial,
            firmware=proto.firmware_text(bcd) if bcd is not None else "",
            gain=config.gain or 0,
            bias=0,
            lld_channel=config.lld_channel or 0,
        )
        return settings, error


class _Session:
    """The streaming state of one plugged unit (lives on the event loop)."""

    def __init__(
        self,
        plug: Plug,
        gr1: GR1,
        config: DriverConfig,
        clock_ns: Callable[[], int],
        rois: RoiSet | None = None,
    ) -> None:
        assert plug.counts is not None and plug.peaks is not None and plug.spectra is not None
        self.plug = plug
        self.gr1 = gr1
        self.config = config
        self.clock_ns = clock_ns
        self.sensor_id = plug.sensor_id
        start = clock_ns()
        rois = rois if rois is not None else RoiSet(config.roi_lines_keV)
        self.acc = Accumulator(
            uas_id=plug.uas,
            sensor_id=self.sensor_id,
            start_t_ns=start,
            energy_cal_keV=config.energy_cal_keV,
            rois=rois_around(rois.lines, config.fwhm_model_keV),
            window_ns=config.window_ns,
            dead_time_s=proto.DEAD_TIME_PER_EVENT_S,
            dose=True,
        )
        self._recent_dose: deque[tuple[float, float]] = deque(maxlen=DOSE_SUMMARY_WINDOWS)
        """(H*(10) µSv/h, live time) of the latest windows, for the health summary."""
        self.analyzer = PeakAnalyzer(
            n_chunks=config.peak_chunks,
            n_channels=proto.N_CHANNELS,
            energy_cal_keV=config.energy_cal_keV,
            fwhm_model_keV=config.fwhm_model_keV,
            max_drift=config.max_gain_drift,
            max_gain_unc=config.max_gain_unc,
        )
        self.rois = rois
        self._rois_version = rois.version
        self.pending: list[Chunk] = []
        self.analysis: asyncio.Task[None] | None = None
        self._group: asyncio.TaskGroup | None = None
        """The session's TaskGroup while `run` runs: owner of the ticker and the analyses."""
        self._staged: list[bytes] = []
        """Raw reports read in one count window and not decoded yet."""
        self._staged_t_ns = 0
        """Host time of the latest staged read."""
        self._staged_window = 0
        """Index of the staged reads' window, counted from the accumulator's open window."""
        self._late_events = 0
        self._skipped_windows = 0
        self._rejected_corrections = 0

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        reader: asyncio.Future[None] = loop.create_future()
        fd = self.gr1.fileno()
        loop.add_reader(fd, self._on_readable, reader)
        # The ticker and the analyses run in the session's TaskGroup: a failing ticker ends
        # the session with its error, and leaving cancels whatever still runs.
        async with task_group() as group:
            self._group = group
            ticker = group.create_task(self._tick(), name=f"tick:{self.sensor_id}")
            try:
                await asyncio.wait({reader, ticker}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                loop.remove_reader(fd)
                # Count what was read before the end, also when the unplug event cancelled the
                # session first (the window never closes; its events are in the health counters).
                self._add_staged()
                self._group = None
                ticker.cancel()
                if self.analysis is not None:
                    self.analysis.cancel()
                reader.cancel()
        if not reader.cancelled():
            reader.result()  # a driver error ends the session as an error

    # --- reader ------------------------------------------------------------------------------

    def _on_readable(self, reader: asyncio.Future[None]) -> None:
        """Loop callback: stage every pending report; the device's end ends `reader`."""
        if reader.done():
            return
        t_ns = self.clock_ns()
        try:
            reports = self.gr1.read_reports()
        except DeviceGone as gone:
            _log_gone(self.plug.event.devnode, gone)
            reader.set_result(None)
            return
        except Exception as error:  # a driver error ends the session as an error
            reader.set_exception(error)
            return
        if reports:
            self._on_reports(t_ns, reports)

    def _sync_rois(self) -> None:
        """Take up ROIs the fleet's identifications added, before the next window closes."""
        if self.rois.version != self._rois_version:
            self._rois_version = self.rois.version
            self.acc.set_rois(rois_around(self.rois.lines, self.config.fwhm_model_keV))

    def _window_index(self, t_ns: int) -> int:
        return (t_ns - self.acc.window_start_ns) // self.acc.window_ns

    def _on_reports(self, t_ns: int, reports: list[bytes]) -> None:
        """Stage reports read at `t_ns`; a read in a later window first adds the staged ones."""
        self.plug.data_arrived()
        self._sync_rois()
        if self._staged and self._window_index(t_ns) != self._staged_window:
            self._add_staged()
        if not self._staged:
            self._publish(self.acc.flush(t_ns))  # windows over before this read, as `add` would
            self._staged_window = self._window_index(t_ns)
        self._staged.extend(reports)
        self._staged_t_ns = t_ns

    def _add_staged(self) -> None:
        """Decode the staged reports at once and add them to their window."""
        if not self._staged:
            return
        reports, self._staged = self._staged, []
        decoded = self.gr1.decode(reports)
        counters = decoded.counters
        runtime = self.plug.runtime
        runtime.count("czt_reports", len(reports))
        runtime.count("czt_events", counters.events)
        for reason in REJECT_REASONS:
            n = getattr(counters, reason)
            if n:
                runtime.count(f"czt_{reason}", n)
        self._publish(self.acc.add(decoded.channels, self._staged_t_ns, counters.rejected))

    def _close_windows(self, now: int) -> None:
        """Add what is staged, then publish every window that ended by `now`."""
        self._sync_rois()
        self._add_staged()
        self._publish(self.acc.flush(now))

    def _publish(self, batches: list) -> None:
        assert self.plug.counts is not None
        for batch in batches:
            self.plug.counts.put(batch)
            if batch.dose_rate_usv_h >= 0.0:
                self._recent_dose.append((batch.dose_rate_usv_h, batch.live_time_s))
        if batches and self._recent_dose:
            live = sum(t for _, t in self._recent_dose)
            dose = sum(d * t for d, t in self._recent_dose) / live if live > 0 else 0.0
            self.plug.summary = f"H*(10) {dose:.3g} µSv/h"
        runtime = self.plug.runtime
        if self.acc.late_events != self._late_events:
            runtime.count("czt_late_events", self.acc.late_events - self._late_events)
            self._late_events = self.acc.late_events
        if self.acc.skipped_windows != self._skipped_windows:
            runtime.count("czt_skipped_windows", self.acc.skipped_windows - self._skipped_windows)
            self._skipped_windows = self.acc.skipped_windows

    # --- ticker ------------------------------------------------------------------------------

    async def _tick(self) -> None:
        """Close windows on time; every `period_windows` closed windows, close a period."""
        acc = self.acc
        period_windows = self.config.period_windows
        next_period_seq = acc.seq + period_windows
        while True:
            to_end_ns = acc.window_start_ns + acc.window_ns - self.clock_ns()
            await asyncio.sleep(min(max(0, to_end_ns), acc.window_ns) * 1e-9 + TICK_SLACK_S)
            now = self.clock_ns()
            self._close_windows(now)
            if acc.seq >= next_period_seq:
                self._close_period(now)
                while next_period_seq <= acc.seq:
                    next_period_seq += period_windows

    def _close_period(self, now: int) -> None:
        """Publish the period's spectrum, start the next, queue the period for analysis."""
        plug, acc = self.plug, self.acc
        assert plug.spectra is not None
        spectrum = acc.spectrum(now, plug.spectra.next_seq(), self.config.fwhm_model_keV)
        plug.publish_spectrum(spectrum)
        self.pending.append(
            Chunk(
                start_t_ns=spectrum.t_ns,
                real_time_s=spectrum.real_time_s,
                live_time_s=spectrum.live_time_s,
                counts=acc.histogram.copy(),
            )
        )
        acc.reset_spectrum(now)
        if self.analysis is None or self.analysis.done():
            assert self._group is not None, "periods close in the ticker, inside run's group"
            chunks, self.pending = self.pending, []
            self.analysis = self._group.create_task(self._analyze(chunks))
        else:
            plug.runtime.count("czt_analysis_behind")

    async def _analyze(self, chunks: list[Chunk]) -> None:
        """Peak search in a worker thread; the result is published from the loop."""
        runtime = self.plug.runtime
        started = time.perf_counter()
        try:
            result: WindowAnalysis = await asyncio.to_thread(self.analyzer.update, chunks)
        except Exception as error:  # a library failure costs one report, never the stream
            runtime.count("czt_analysis_errors")
            log.warning(
                "peak analysis failed",
                exc_info=error,
                extra={"fields": {"sensor": self.sensor_id, "reason": repr(error)}},
            )
            return
        runtime.count("czt_analysis_us_total", int((time.perf_counter() - started) * 1e6))
        if result.energy_cal_keV != self.acc.energy_cal_keV:
            self.acc.recalibrate(result.energy_cal_keV)
            log.info(
                "gain drift corrected",
                extra={
                    "fields": {"sensor": self.sensor_id, "energy_cal_keV": result.energy_cal_keV}
                },
            )
        assert self.plug.peaks is not None
        report, rejected = peak_report(
            result, uas_id=self.plug.uas, sensor_id=self.sensor_id, seq=self.plug.peaks.next_seq()
        )
        if rejected:
            runtime.count("czt_peaks_rejected", rejected)
        self.plug.peaks.put(report)
        if self.analyzer.rejected_corrections != self._rejected_corrections:
            runtime.count(
                "czt_gain_corrections_rejected",
                self.analyzer.rejected_corrections - self._rejected_corrections,
            )
            self._rejected_corrections = self.analyzer.rejected_corrections
