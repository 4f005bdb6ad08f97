"""The blocking side of a CLYC plug session: one thread that owns the eMorpho driver.

Why a thread of its own: every driver call blocks (bounded by its timeout) and calls on one
driver must not overlap, so exactly one thread talks to the device for the whole session and
the event loop never waits on the tty. The thread opens the port, reads the identity, starts
list mode, then loops: at the end of every count window read every buffer the device has
ready (and every `poll_interval_s` in between while buffers come fast), read the statistics
counters and hand the window's raw buffers over (`Chunk`). It reports through a
`post` callback (the service wraps `loop.call_soon_threadsafe`), always ending with `Ended`.

`stop()` never blocks: the thread notices at once between requests, else after the request
under way (≤ the driver timeout), stops list mode if the device is still there, and closes
the port. The service does not wait for it, so an unplug is withdrawn from the mesh at once;
a new session on the same device node joins the old thread first (the port is opened exclusively).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from services.sensor_clyc.driver import DeviceInfo, EmorphoDriver, EmorphoError, Statistics
from services.sensor_clyc.recorder import ListModeRecorder

log = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S = 2.0
"""Driver transaction timeout: a live eMorpho answers in milliseconds."""
MID_WINDOW_POLL_BUFFERS = 2
"""Poll between window ends while the last window brought at least this many buffers."""


@dataclass(frozen=True, slots=True)
class Opened:
    """The device is open, identified and in list mode; `baseline` is the counters right after."""

    info: DeviceInfo
    baseline: Statistics
    t_ns: int


@dataclass(frozen=True, slots=True)
class Chunk:
    """One count window: the raw buffers read in it, then the counters and the host UTC."""

    buffers: list[bytes]
    stats: Statistics
    t_ns: int
    record_error: str = ""
    """Set once if writing the capture failed (recording then stops, streaming goes on)."""
    backlog: bool = False
    """Draining the device's finished buffers at the window's end took longer than a window:
    the reader is not keeping up (counts lag their window; a full FIFO would lose buffers)."""


@dataclass(frozen=True, slots=True)
class Ended:
    """The thread is done: `error` is why (empty when stopped on request)."""

    error: str = ""
    device_error: bool = False
    """True for an `EmorphoError` (unplug, timeout, rejected reply), False for anything else."""


Item = Opened | Chunk | Ended


class Acquisition:
    """Runs one eMorpho in a dedicated thread for one plug session."""

    def __init__(
        self,
        port: str,
        window_s: float,
        post: Callable[[Item], None],
        *,
        recorder: ListModeRecorder | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        driver_factory: Callable[..., EmorphoDriver] = EmorphoDriver,
    ) -> None:
        self.port = port
        self.window_s = window_s
        self.recorder = recorder
        self._post = post
        self._driver = driver_factory(port, timeout_s=timeout_s)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"emorpho {port}", daemon=False)

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        """Ask the thread to finish; returns at once."""
        self._stop.set()

    def _emit(self, item: Item) -> None:
        try:
            self._post(item)
        except RuntimeError:  # the event loop is closed: nobody listens any more
            self._stop.set()

    def _run(self) -> None:
        drv = self._driver
        ended = Ended()
        failed = False
        try:
            drv.open()
            info = drv.read_info()
            drv.start_list_mode()
            self._emit(Opened(info, drv.read_statistics(), time.time_ns()))
            self._loop(drv)
        except EmorphoError as error:
            failed = True
            ended = Ended(str(error), device_error=True)
        except Exception as error:  # reported to the session, which logs and counts it
            failed = True
            ended = Ended(f"{type(error).__name__}: {error}")
        finally:
            if not failed:
                self._stop_list_mode(drv)
            drv.close()
            if self.recorder is not None:
                self.recorder.close()
            self._emit(ended)

    def _loop(self, drv: EmorphoDriver) -> None:
        """Per count window: drain the finished buffers at its end and read the statistics;
        while buffers come faster than one a window, also poll every `poll_interval_s`.

        Why not always poll: a buffer is counted in the window at whose end it is read, and
        a buffer finished during a window is read by that window's end poll anyway, so extra
        polls change no count. They only keep the device FIFO short, which matters once
        several buffers fill per window; below that (field rates: a buffer holds 340 events,
        ≤ 1 a window below 3.4 kcps) each poll was a thread wake-up and a request on both
        ends of the link for nothing. No status is read twice in a row either: at a window's
        end the drain's status read is the poll (reading it again right before and after the
        statistics, as `read_buffer(timeout)` per window did, was 2 of 5 requests a window).
        """
        window_end = time.monotonic() + self.window_s
        pending: list[bytes] = []
        record_error = ""
        poll_mid_window = True  # until a window shows the buffers come slowly
        while True:
            wait_s = window_end - time.monotonic()
            if poll_mid_window:
                wait_s = min(drv.poll_interval_s, wait_s)
            if self._stop.wait(max(0.0, wait_s)):
                return
            now = time.monotonic()
            at_end = now >= window_end
            # Mid-window, reading stops at the window's end; at the end, after a window's
            # worth of back-to-back reads (the reader is not keeping up).
            limit = now + self.window_s if at_end else window_end
            backlog = False
            while (raw := drv.read_buffer(timeout_s=0.0)) is not None:
                pending.append(raw)
                record_error = self._record(raw) or record_error
                if time.monotonic() > limit:
                    backlog = at_end
                    break
            if not at_end:
                continue
            stats = drv.read_statistics()
            poll_mid_window = len(pending) >= MID_WINDOW_POLL_BUFFERS
            self._emit(Chunk(pending, stats, time.time_ns(), record_error, backlog))
            pending, record_error = [], ""
            window_end = max(window_end + self.window_s, time.monotonic())

    def _record(self, raw: bytes) -> str:
        """Append the buffer to the capture; on failure stop recording and say why."""
        if self.recorder is None:
            return ""
        try:
            self.recorder.write(raw)
        except OSError as error:
            recorder, self.recorder = self.recorder, None
            try:
                recorder.close()
            except OSError as close_error:
                return f"{recorder.path}: {error}; closing failed too: {close_error}"
            return f"{recorder.path}: {error}"
        return ""

    def _stop_list_mode(self, drv: EmorphoDriver) -> None:
        try:
            drv.stop_list_mode()
        except EmorphoError as error:  # the device left while we stopped: nothing to undo
            log.debug(
                "stop list mode failed", extra={"fields": {"port": self.port, "reason": str(error)}}
            )
