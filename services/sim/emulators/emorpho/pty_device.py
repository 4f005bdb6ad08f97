"""The emulated eMorpho on a pseudo-terminal, so the driver opens it like /dev/ttyUSB0.

On real hardware the FT245 FIFO bound to ftdi_sio appears as a tty; here
`os.openpty()` gives one in raw mode and a thread moves bytes between the pty
master and `EmulatedEmorpho`. The driver cannot tell the difference: it opens
`PtyEmorpho.path` with pyserial.

`vanish()` imitates unplugging: the pty disappears (optionally after sending only
part of the next reply), and the driver's next read fails with an OS error.
"""

from __future__ import annotations

import array
import contextlib
import fcntl
import os
import select
import termios
import threading
import time
import tty
from collections.abc import Callable, Sequence

from services.sim.emulators.emorpho.device import EmulatedEmorpho
from shared.devices.emorpho.protocol import ProtocolError, RequestDecoder

_WRITE_TIMEOUT_S = 1.0


class PtyEmorpho:
    """Serves an `EmulatedEmorpho` on a pty until `close()` or `vanish()`."""

    def __init__(
        self,
        device: EmulatedEmorpho | None = None,
        *,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        poll_s: float = 0.02,
    ) -> None:
        self.device = device or EmulatedEmorpho()
        self._clock_ns = clock_ns
        self._poll_s = poll_s
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
        self._cut_after: int | None = None
        self._decoder = RequestDecoder()
        self.dropped_replies = 0
        self.failure: OSError | None = None
        self._thread = threading.Thread(
            target=self._run, name=f"pty-emorpho {self.path}", daemon=True
        )
        self._closed = False

    def __enter__(self) -> PtyEmorpho:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        self._thread.start()

    def set_rates(
        self, gamma_cps: float, neutron_cps: float, line_weights: Sequence[float] | None = None
    ) -> None:
        """Incident gamma and thermal-neutron rates (and gamma line mix), settable at run time
        by the simulator."""
        self.device.set_rates(gamma_cps, neutron_cps, line_weights)

    def vanish(self, after_bytes: int | None = None) -> None:
        """Unplug: now, or part-way (after `after_bytes`) through the next longer reply."""
        if after_bytes is None:
            self.close()
        else:
            self._cut_after = int(after_bytes)

    def close(self) -> None:
        """Stop serving and remove the pty (idempotent)."""
        if self._closed:
            return
        self._stop.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._release()

    def _release(self) -> None:
        if self._closed:
            return
        self._closed = True
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select([self._master, self._wake_r], [], [], self._poll_s)
                self.device.advance(self._clock_ns())
                if self._master not in ready:
                    continue
                try:
                    data = os.read(self._master, 65536)
                except BlockingIOError:
                    continue
                except OSError as exc:  # pty torn down under us: stop serving, keep why
                    self.failure = exc
                    self._stop.set()
                    return
                if not data:
                    continue
                for item in self._decoder.feed(data):
                    if isinstance(item, ProtocolError):
                        self.device.errors += 1
                        continue
                    reply = self.device.handle(item, self._clock_ns())
                    if self._cut_after is not None and len(reply) > self._cut_after:
                        self._write(reply[: self._cut_after])
                        self._wait_drained()
                        self._stop.set()
                        return
                    self._write(reply)
        finally:
            if self._stop.is_set() and threading.current_thread() is self._thread:
                self._release()

    def _wait_drained(self, timeout_s: float = 1.0) -> None:
        """Wait until the reader took the bytes (a hang-up would discard them)."""
        start = time.monotonic()
        pending = array.array("i", [0])
        seen = False
        while (elapsed := time.monotonic() - start) < timeout_s:
            fcntl.ioctl(self._slave, termios.FIONREAD, pending)
            seen = seen or pending[0] > 0
            # bytes may still be in flight to the slave side: wait for them to show up
            if pending[0] == 0 and (seen or elapsed > 0.2):
                return
            time.sleep(0.002)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + _WRITE_TIMEOUT_S
        while view:
            try:
                n = os.write(self._master, view)
                view = view[n:]
            except BlockingIOError:
                if time.monotonic() > deadline or self._stop.is_set():
                    self.dropped_replies += 1
                    return
                select.select([], [self._master], [], 0.05)
