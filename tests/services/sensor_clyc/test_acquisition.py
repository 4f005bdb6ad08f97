"""The reader thread against the pty emulator: open, chunks, recording, stop, unplug."""

from __future__ import annotations

import queue
from collections import Counter
from pathlib import Path

from services.sensor_clyc.acquisition import Acquisition, Chunk, Ended, Item, Opened
from services.sensor_clyc.pipeline import PipelineConfig
from services.sensor_clyc.recorder import ListModeRecorder
from services.sensor_clyc.sensor import ClycServiceConfig, EmorphoSensor
from services.sim.emulators.emorpho import EmulatedEmorpho, PtyEmorpho
from shared.device_events import DeviceEvent
from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.protocol import USB_PID, USB_VID


def _chunks(items: queue.Queue[Item], n: int) -> list[Chunk]:
    out = []
    while len(out) < n:
        item = items.get(timeout=5)
        assert isinstance(item, Chunk), item
        out.append(item)
    return out


def _until_ended(items: queue.Queue[Item]) -> Ended:
    while True:
        item = items.get(timeout=5)
        if isinstance(item, Ended):
            return item


def test_chunks_per_window_recorded_as_read_and_clean_stop(tmp_path: Path) -> None:
    items: queue.Queue[Item] = queue.Queue()
    with PtyEmorpho(EmulatedEmorpho(serial="EMU-9", seed=2)) as emu:
        emu.set_rates(20_000.0, 1_000.0)
        recorder = ListModeRecorder(tmp_path / "cap.bin", append=True)
        acq = Acquisition(emu.path, 0.1, items.put, recorder=recorder)
        acq.start()
        opened = items.get(timeout=5)
        assert isinstance(opened, Opened)
        assert opened.info.serial == "EMU-9" and opened.baseline.real_time_s < 0.01
        chunks = _chunks(items, 5)
        acq.stop()
        ended = _until_ended(items)
        acq.thread.join(2)
        assert not acq.thread.is_alive()
        assert ended == Ended()  # stopped on request, no error
        assert not emu.device.lm_running  # list mode was stopped on the way out
    assert all(c.stats.real_time_s > 0 for c in chunks)
    assert [c.stats.real_time_s for c in chunks] == sorted(c.stats.real_time_s for c in chunks)
    assert sum(len(c.buffers) for c in chunks) > 0
    read = b"".join(b for c in chunks for b in c.buffers)
    assert (tmp_path / "cap.bin").read_bytes()[: len(read)] == read  # exactly as read


def test_unplug_ends_with_a_device_error() -> None:
    items: queue.Queue[Item] = queue.Queue()
    with PtyEmorpho(EmulatedEmorpho(serial="EMU-9", seed=2)) as emu:
        emu.set_rates(5_000.0, 0.0)
        acq = Acquisition(emu.path, 0.05, items.put, timeout_s=0.3)
        acq.start()
        assert isinstance(items.get(timeout=5), Opened)
        _chunks(items, 2)
        emu.vanish()
        ended = _until_ended(items)
    acq.thread.join(2)
    assert ended.device_error and ended.error


def test_missing_device_ends_before_opened() -> None:
    items: queue.Queue[Item] = queue.Queue()
    acq = Acquisition("/nonexistent/tty", 0.1, items.put)
    acq.start()
    ended = items.get(timeout=5)
    assert isinstance(ended, Ended) and ended.device_error and "cannot open" in ended.error


def test_driver_accepts_only_emorpho_ttys() -> None:
    sensor = EmorphoSensor(ClycServiceConfig(pipeline=PipelineConfig()))

    def event(subsystem: str, vendor: int, product: int) -> DeviceEvent:
        return DeviceEvent(
            action="add", devnode="/dev/x", subsystem=subsystem, vendor_id=vendor,
            product_id=product, serial="S",
        )  # fmt: skip

    assert sensor.accepts(event("tty", USB_VID, USB_PID))
    assert not sensor.accepts(event("hidraw", USB_VID, USB_PID))
    assert not sensor.accepts(event("tty", 0x0403, USB_PID))  # a plain FTDI cable
    assert not sensor.accepts(event("tty", USB_VID, 0x6002))


def test_recording_failure_stops_recording_not_streaming() -> None:
    items: queue.Queue[Item] = queue.Queue()
    with PtyEmorpho(EmulatedEmorpho(serial="EMU-9", seed=2)) as emu:
        emu.set_rates(20_000.0, 0.0)
        acq = Acquisition(emu.path, 0.1, items.put, recorder=ListModeRecorder("/dev/full"))
        acq.start()
        assert isinstance(items.get(timeout=5), Opened)
        chunks = _chunks(items, 4)
        acq.stop()
        assert _until_ended(items) == Ended()
    errors = [c.record_error for c in chunks if c.record_error]
    assert len(errors) == 1 and "/dev/full" in errors[0]
    assert sum(len(c.buffers) for c in chunks) > len(chunks)  # buffers kept coming


class CountingEmorpho(EmulatedEmorpho):
    """Counts the requests it answers, per block address."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.requests: Counter[int] = Counter()

    def handle(self, req: p.Request, now_ns: int) -> bytes:
        self.requests[req.address] += 1
        return super().handle(req, now_ns)


def _requests_in_chunks(device: CountingEmorpho, gamma_cps: float, n: int) -> tuple:
    items: queue.Queue[Item] = queue.Queue()
    with PtyEmorpho(device) as emu:
        emu.set_rates(gamma_cps, 0.0)
        acq = Acquisition(emu.path, 0.1, items.put)
        acq.start()
        assert isinstance(items.get(timeout=5), Opened)
        _chunks(items, 2)  # the first window always polls mid-window
        before = Counter(device.requests)
        chunks = _chunks(items, n)
        during = Counter(device.requests)
        during.subtract(before)
        acq.stop()
        assert _until_ended(items) == Ended()
    return chunks, {a: k for a, k in during.items() if k}


def test_a_slow_window_costs_one_status_poll_and_the_statistics() -> None:
    """No buffers: 2 requests a window (it was 5: a status poll every 50 ms, and the status
    read again right before and after the statistics)."""
    chunks, during = _requests_in_chunks(CountingEmorpho(serial="EMU-9", seed=2), 0.0, 8)
    assert all(not c.buffers for c in chunks)
    assert set(during) <= {p.Address.MA_STATISTICS, p.Address.MA_RESULTS}
    assert during[p.Address.MA_STATISTICS] in (8, 9)
    assert during[p.Address.MA_RESULTS] in (8, 9)


def test_fast_buffers_are_also_polled_for_mid_window() -> None:
    """Several buffers a window: a status poll every 50 ms as well (the FIFO stays short)."""
    chunks, during = _requests_in_chunks(CountingEmorpho(serial="EMU-9", seed=2), 30_000.0, 8)
    buffers = sum(len(c.buffers) for c in chunks)
    assert buffers >= 2 * 8
    # Per window an end poll and one more status read after each buffer, and a mid-window
    # poll in each window whose thread woke before the window's end: all 8 on a quiet
    # machine, fewer when other jobs delay the thread (the test asked for 6 and failed under
    # load), so at least half. Without mid-window polls it would be 8 + buffers.
    assert during[p.Address.MA_RESULTS] >= 8 + buffers + 8 // 2
