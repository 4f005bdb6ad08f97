"""The GR1 `SensorDriver` without a mesh: a recording plug, the emulator on its socket."""

from __future__ import annotations

import argparse
import asyncio
import itertools
import socket
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from services.commands._config import config_from_flags
from services.commands.sensor import add_czt_arguments
from services.sensor_czt.config import CztConfig
from services.sensor_czt.driver import DriverConfig, GR1Driver, _Session
from services.sensor_czt.gr1 import GR1
from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import GammaLine
from shared.cli_args import roi as parse_roi
from shared.clock import ManualClock
from shared.device_events import DeviceEvent
from shared.devices.gr1 import protocol as proto
from shared.devices.gr1.hid import ReportError
from shared.messages import CountBatch, PeakReport, SensorInfo, Spectrum


class Recorder:
    """A publisher stand-in: numbers and keeps what is put."""

    def __init__(self) -> None:
        self.messages: list = []
        self._seq = 0

    def next_seq(self) -> int:
        self._seq += 1
        return self._seq - 1

    def put(self, message) -> None:
        self.messages.append(message)


class Runtime:
    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


class FakePlug:
    """What the driver uses of `shared.plug_sessions.Plug`, recording instead of publishing."""

    def __init__(self, event: DeviceEvent) -> None:
        self.event = event
        self.uas = "u1"
        self.runtime = Runtime()
        self.info: SensorInfo | None = None
        self.counts = Recorder()
        self.spectra = Recorder()
        self.peaks = Recorder()
        self.data = 0

    @property
    def sensor_id(self) -> str:
        assert self.info is not None
        return self.info.sensor_id

    def announce(self, info: SensorInfo) -> None:
        self.info = info

    def publish_spectrum(self, spectrum: Spectrum) -> None:
        self.spectra.put(spectrum)

    def data_arrived(self) -> None:
        self.data += 1


class DecodingGR1:
    """What a session uses of `GR1` when reads are fed to it by hand: decoding."""

    def decode(self, reports: list[bytes]) -> proto.DecodedEvents:
        return proto.decode_reports(reports)


def _event(devnode: str = "/dev/hidraw0", **overrides) -> DeviceEvent:
    fields = {
        "action": "add", "devnode": devnode, "subsystem": "hidraw", "vendor_id": 0x04D8,
        "product_id": 0x0101, "serial": "GR1A-7", "bcd_device": 0x0102, **overrides,
    }  # fmt: skip
    return DeviceEvent(**fields)


def test_accepts_gr1_hidraw_nodes_with_a_matching_serial() -> None:
    driver = GR1Driver(DriverConfig(serial_glob="GR1A-*"))
    assert driver.accepts(_event())
    assert driver.accepts(_event(product_id=0x0000))
    assert not driver.accepts(_event(subsystem="tty"))
    assert not driver.accepts(_event(product_id=0x000A))
    assert not driver.accepts(_event(vendor_id=0x1FA4))
    assert not driver.accepts(_event(serial="OTHER-1"))


@pytest.fixture
def emulator(short_dir: Path):
    emu = EmulatedGR1("GR1A-7", device_dir=short_dir / "dev", socket_dir=short_dir, seed=5)
    emu.set_rates([GammaLine(661.657, 1.0)], source_cps=3000.0)
    emu.plug()
    yield emu
    emu.unplug()


async def test_serve_streams_counts_spectra_peaks_and_returns_at_unplug(emulator) -> None:
    config = DriverConfig(
        spectrum_period_ns=400_000_000, peaks_window_s=0.8, gain=7, lld_channel=40
    )
    plug = FakePlug(_event(str(emulator.socket_path)))
    session = asyncio.create_task(GR1Driver(config).serve(plug))  # type: ignore[arg-type]
    try:
        for _ in range(200):
            if len(plug.peaks.messages) >= 2:
                break
            await asyncio.sleep(0.02)
    finally:
        emulator.unplug()
    await asyncio.wait_for(session, 5.0)  # DeviceGone ends the session without an error
    info = plug.info
    assert info is not None
    assert (info.sensor_id, info.model, info.gain, info.lld_channel) == (
        "czt-GR1A-7",
        "GR1-A",
        7,
        40,
    )
    assert emulator.device.lld_channel == 40 and emulator.device.gain == 7
    batches: list[CountBatch] = plug.counts.messages
    assert len(batches) >= 8
    assert [b.seq for b in batches] == list(range(len(batches)))
    starts = [b.t_ns for b in batches]
    assert all(b - a == 100_000_000 for a, b in itertools.pairwise(starts))
    assert {r.name for r in batches[-1].rois} >= {"cs137_662", "k40_1461"}
    assert sum(b.gross_counts for b in batches) > 0
    spectrum: Spectrum = plug.spectra.messages[0]
    assert len(spectrum.counts) == 4096 and list(spectrum.energy_cal_keV) == [0.0, 0.75]
    report: PeakReport = plug.peaks.messages[-1]
    assert "Cs137" in [n.name for n in report.nuclides]
    assert plug.runtime.counters["czt_events"] > 0
    assert plug.runtime.counters["czt_analysis_errors"] == 0


def test_rejected_reports_are_counted_and_reach_the_batch() -> None:
    clock = ManualClock(10_000_000_000)
    plug = FakePlug(_event())
    plug.info = SensorInfo(
        t_ns=0, seq=0, uas_id="u1", sensor_id="czt-GR1A-7", kind="czt", model="GR1-A",
        serial="GR1A-7", n_channels=4096,
    )  # fmt: skip
    session = _Session(plug, DecodingGR1(), DriverConfig(), clock.time_ns)  # type: ignore[arg-type]
    good = proto.encode_events(np.array([100, 883, 883]))
    bad_id = bytes([0x05]) + good[0][1:]
    clock.advance(50_000_000)
    session._on_reports(clock.time_ns(), [*good, good[0][:10], bad_id])
    clock.advance(100_000_000)
    session._close_windows(clock.time_ns())
    counters = plug.runtime.counters
    assert (counters["czt_wrong_length"], counters["czt_wrong_report_id"]) == (1, 1)
    assert counters["czt_events"] == 3
    [batch] = plug.counts.messages
    assert (batch.gross_counts, batch.dropped_events) == (3, 2)
    assert plug.data == 1


async def test_unreadable_settings_fall_back_to_usb_identity(emulator, monkeypatch) -> None:
    def refuse(self: GR1) -> int:
        raise ReportError("get report 0x82: stalled")

    monkeypatch.setattr(GR1, "read_gain", refuse)
    plug = FakePlug(_event(str(emulator.socket_path), serial="GR1A-7", bcd_device=0x0203))
    session = asyncio.create_task(GR1Driver(DriverConfig(lld_channel=50)).serve(plug))  # type: ignore[arg-type]
    for _ in range(200):
        if plug.counts.messages:
            break
        await asyncio.sleep(0.01)
    emulator.unplug()
    await asyncio.wait_for(session, 5.0)
    assert plug.info is not None
    assert (plug.info.serial, plug.info.firmware, plug.info.lld_channel) == ("GR1A-7", "2.03", 50)
    assert plug.runtime.counters["czt_settings_unreadable"] == 1


def _config(*argv: str) -> CztConfig:
    parser = argparse.ArgumentParser()
    add_czt_arguments(parser)
    return config_from_flags(parser, CztConfig, parser.parse_args(["--uas", "u1", *argv]))


def test_flags_build_the_driver_config() -> None:
    config = _config(
        "--window-s", "0.25", "--spectrum-period-s", "2", "--peaks-window-s", "10",
        "--roi", "cs137_662:661.66", "--roi", "i131:364.5", "--lld", "40",
    ).driver_config()  # fmt: skip
    assert config.window_ns == 250_000_000 and config.spectrum_period_ns == 2_000_000_000
    assert config.peak_chunks == 5
    assert config.roi_lines_keV == (("cs137_662", 661.66), ("i131", 364.5))
    assert config.lld_channel == 40 and config.gain is None
    assert [name for name, _ in _config().driver_config().roi_lines_keV][:2] == [
        "am241_60",
        "cs137_662",
    ]
    assert _config("--gain", "0x28").gain == 40


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--roi", "a:1", "--roi", "a:2"), "argument --roi: ROI names must be unique"),
        (
            ("--spectrum-period-s", "5", "--peaks-window-s", "1"),
            "--peaks-window-s: the peak window",
        ),
        (
            ("--window-s", "2", "--spectrum-period-s", "1"),
            "--spectrum-period-s: the spectrum period",
        ),
        (
            (
                "--window-s",
                "0.0001",
            ),
            "argument --window-s: count window",
        ),
        (
            (
                "--gain",
                "256",
            ),
            "argument --gain: Expected `int` <= 255",
        ),
        (
            (
                "--lld",
                "5000",
            ),
            "argument --lld",
        ),
        (
            (
                "--roi",
                "cs 137:662",
            ),
            "argument --roi: not an id",
        ),
        (
            (
                "--roi",
                "x:-1",
            ),
            "argument --roi: Expected `float` > 0.0",
        ),
        (
            (
                "--roi",
                "x:nan",
            ),
            "argument --roi",
        ),
        (
            (
                "--uas",
                "u/1",
            ),
            "argument --uas: not an id",
        ),
    ],
)
def test_bad_flags_exit_2_naming_the_flag(argv, message, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        _config(*argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("text", ["cs137", ":662", "x:abc"])
def test_bad_roi_flags_are_refused(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        parse_roi(text)


@pytest.mark.parametrize("argv", [("--lld", "2"), ("--gain", "256"), ("--window-s", "0")])
def test_out_of_range_flags_are_refused(argv, capsys) -> None:
    with pytest.raises(SystemExit):
        _config(*argv)


async def test_a_device_gone_before_open_ends_the_session_quietly(short_dir: Path) -> None:
    plug = FakePlug(_event(str(short_dir / "unplugged.sock")))
    await GR1Driver(DriverConfig()).serve(plug)  # type: ignore[arg-type]
    assert plug.info is None and not plug.counts.messages


def _info() -> SensorInfo:
    return SensorInfo(
        t_ns=0, seq=0, uas_id="u1", sensor_id="czt-GR1A-7", kind="czt", model="GR1-A",
        serial="GR1A-7", n_channels=4096,
    )  # fmt: skip


def test_staged_reads_give_the_counts_of_decoding_read_by_read() -> None:
    """Reads staged per window and decoded at once = each read decoded and added on arrival.

    Reads at random times (several per window, windows without any, one just after a window's
    end before the ticker, one stamped before the open window after a clock step back), with
    wrong-ID and truncated reports among them; the ticker closes windows at random moments.
    """
    rng = np.random.default_rng(3)
    start_ns = 10_000_000_000
    clock = ManualClock(start_ns)
    plug = FakePlug(_event())
    plug.info = _info()
    session = _Session(plug, DecodingGR1(), DriverConfig(), clock.time_ns)  # type: ignore[arg-type]
    ref_plug = FakePlug(_event())
    ref_plug.info = _info()
    reference = _Session(ref_plug, None, DriverConfig(), clock.time_ns)  # type: ignore[arg-type]
    ref_batches: list[CountBatch] = []
    t_ns = start_ns
    for step in range(400):
        t_ns += int(rng.integers(1_000_000, 60_000_000))
        if step == 200:
            t_ns -= 150_000_000  # the host clock stepped back
        channels = rng.integers(0, 4096, size=int(rng.integers(1, 70)))
        reports = proto.encode_events(channels)
        if step % 37 == 0:
            reports.append(bytes([0x05]) + reports[0][1:])
        if step % 53 == 0:
            reports.append(reports[0][:10])
        clock.set(t_ns)
        if rng.random() < 0.3:
            session._close_windows(t_ns)
            ref_batches += reference.acc.flush(t_ns)
        session._on_reports(t_ns, reports)
        decoded = proto.decode_reports(reports)
        ref_batches += reference.acc.add(decoded.channels, t_ns, decoded.counters.rejected)
    t_ns += 300_000_000
    session._close_windows(t_ns)
    ref_batches += reference.acc.flush(t_ns)
    got: list[CountBatch] = plug.counts.messages
    assert len(got) == len(ref_batches) > 30
    assert got == ref_batches
    assert session.acc.late_events == reference.acc.late_events > 0
    assert np.array_equal(session.acc.histogram, reference.acc.histogram)
    assert plug.data == 400


class QuietGR1(DecodingGR1):
    """A device that never has a report ready (a socket nobody writes to)."""

    def __init__(self) -> None:
        self._ends = socket.socketpair()

    def fileno(self) -> int:
        return self._ends[0].fileno()

    def close(self) -> None:
        for end in self._ends:
            end.close()


async def test_reads_staged_when_the_session_is_cancelled_are_counted() -> None:
    """The unplug event may cancel the session before the reader sees the device go: what
    was read in the open window is still in `czt_events` (the window itself never closes)."""
    plug = FakePlug(_event())
    plug.info = _info()
    gr1 = QuietGR1()
    session = _Session(plug, gr1, DriverConfig(), time.time_ns)  # type: ignore[arg-type]
    session._on_reports(time.time_ns(), proto.encode_events(np.arange(40)))
    running = asyncio.create_task(session.run())
    await asyncio.sleep(0.01)
    running.cancel()
    with pytest.raises(asyncio.CancelledError):
        await running
    gr1.close()
    assert plug.runtime.counters["czt_events"] == 40
    assert plug.runtime.counters["czt_reports"] == 2
