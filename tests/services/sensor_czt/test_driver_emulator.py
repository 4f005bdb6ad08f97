"""Driver ↔ emulator over the socket transport: settings, events, unplug → DeviceGone."""

from __future__ import annotations

import asyncio
import errno
import time
from pathlib import Path

import numpy as np
import pytest

from services.sensor_czt.gr1 import (
    GR1,
    NOMINAL_ENERGY_CAL_KEV,
    NOMINAL_FWHM_MODEL_KEV,
    DeviceGone,
    NotAGR1Error,
)
from services.sim.emulators.gr1 import ControlRefused, EmulatedGR1, GR1Device
from services.sim.emulators.gr1.server import EmulatorServer
from services.sim.gamma_response import GammaLine, gr1_czt
from shared.devices.gr1 import protocol as proto
from shared.devices.gr1.hid import ReportError, ReportType, SeqpacketTransport


@pytest.fixture
def emulator(short_dir: Path):
    emu = EmulatedGR1("GR1A-0042", device_dir=short_dir, seed=3, tick_s=0.002)
    emu.plug()
    yield emu
    emu.unplug()


@pytest.mark.parametrize(
    ("set_type", "get_type"),
    [(ReportType.OUTPUT, ReportType.INPUT), (ReportType.FEATURE, ReportType.FEATURE)],
)
def test_settings_round_trip(emulator: EmulatedGR1, set_type: ReportType, get_type: ReportType):
    with GR1.open(str(emulator.socket_path), set_type=set_type, get_type=get_type) as gr1:
        assert gr1.model == "GR1-A"
        assert gr1.read_serial() == "GR1A-0042"
        assert gr1.read_firmware() == "1.02"
        gr1.set_gain(123)
        gr1.set_bias(45)
        gr1.set_lld(77)
        settings = gr1.read_settings()
    assert (settings.gain, settings.bias, settings.lld_channel) == (123, 45, 77)
    assert settings.serial == "GR1A-0042"
    assert (emulator.device.gain, emulator.device.bias, emulator.device.lld_channel) == (
        123,
        45,
        77,
    )


def test_usb_descriptor_serial_and_firmware_are_preferred(emulator: EmulatedGR1) -> None:
    path = str(emulator.socket_path)
    with GR1.open(path, usb_serial="USB-SERIAL", usb_bcd_device=0x0203) as gr1:
        settings = gr1.read_settings()
    assert (settings.serial, settings.firmware) == ("USB-SERIAL", "2.03")


class _LegacyLLDDevice(GR1Device):
    """Older firmware: no LLD-channel report 0x09, only the shifted legacy 0x01."""

    def handle_set(self, data: bytes) -> None:
        if data[:1] == bytes([proto.Report.SET_LLD]):
            self.counters.control_refused += 1
            raise ControlRefused(errno.EPIPE, "no report 0x09")
        super().handle_set(data)


def test_set_lld_falls_back_to_the_legacy_report(short_dir: Path) -> None:
    device = _LegacyLLDDevice("OLD-1")
    server = EmulatorServer(device, short_dir / "old.sock")
    server.start()
    try:
        with GR1.open(str(short_dir / "old.sock")) as gr1:
            gr1.set_lld(50)
            assert gr1.read_lld() == 50
        assert device.counters.control_refused == 1
    finally:
        server.stop()


def test_unknown_control_report_is_a_report_error(emulator: EmulatedGR1) -> None:
    transport = SeqpacketTransport(str(emulator.socket_path))
    try:
        with pytest.raises(ReportError, match="Broken pipe"):
            transport.get_report(ReportType.INPUT, 0x99, 8)
        with pytest.raises(ReportError):
            transport.set_report(ReportType.OUTPUT, b"\x33\x00")
        with pytest.raises(ReportError, match="Invalid argument"):
            transport.get_report(ReportType.INPUT, proto.Report.GET_SERIAL, 10)
    finally:
        transport.close()


def test_a_device_that_is_not_a_gr1_is_refused(short_dir: Path) -> None:
    device = GR1Device("X-1")
    device.vendor_id = 0x1234
    server = EmulatorServer(device, short_dir / "x.sock")
    server.start()
    try:
        with pytest.raises(NotAGR1Error, match="0x1234"):
            GR1.open(str(short_dir / "x.sock"))
    finally:
        server.stop()


async def test_events_stream_and_unplug_mid_read_raises_device_gone(
    emulator: EmulatedGR1,
) -> None:
    gr1 = GR1.open(str(emulator.socket_path))
    # Rates only once the reader is connected: with no reader, reports are dropped (as hidraw).
    emulator.set_rates([GammaLine(661.657, 1.0)], source_cps=3000.0)
    received = 0
    with pytest.raises(DeviceGone, match="vanished"):
        async with asyncio.timeout(10.0):
            async for batch in gr1.stream():
                received += batch.events.channels.size
                assert batch.events.counters.rejected == 0
                if received >= 500 and emulator.plugged:
                    emulator.unplug()  # mid-stream: the next read finds the device gone
    gr1.close()
    assert received >= 500
    # Every event the device sent reached the driver (socket buffers did not overflow).
    assert received == emulator.device.counters.events
    assert emulator.dropped_reports == 0


def test_control_request_after_unplug_raises_device_gone(emulator: EmulatedGR1) -> None:
    gr1 = GR1.open(str(emulator.socket_path))
    try:
        emulator.unplug()
        with pytest.raises(DeviceGone):
            gr1.read_gain()
    finally:
        gr1.close()


def test_reopen_after_replug(emulator: EmulatedGR1) -> None:
    emulator.unplug()
    with pytest.raises(DeviceGone):
        GR1.open(str(emulator.socket_path))
    emulator.plug()
    with GR1.open(str(emulator.socket_path)) as gr1:
        assert gr1.read_serial() == "GR1A-0042"


# --- the pure device: event statistics -------------------------------------------------------


@pytest.mark.parametrize("source_cps", [50.0, 2000.0])
def test_emulated_event_rate_matches_the_set_rate(source_cps: float) -> None:
    background_cps = GR1Device("BG-1").set_rates([])  # default background alone
    device = GR1Device("RATE-1", seed=11, lld_channel=0)
    expected_cps = device.set_rates([GammaLine(661.657, 1.0)], source_cps=source_cps)
    assert expected_cps == pytest.approx(source_cps + background_cps, rel=1e-9)
    n_events = 0
    for _ in range(200):
        n_events += proto.decode_reports(device.generate(0.05)).channels.size
    expected = expected_cps * 10.0
    # Recorded + lost to dead time = generated ~ Poisson(rate · T): 5 sigma.
    assert abs(n_events + device.counters.lost_dead_time - expected) < 5 * np.sqrt(expected)


def test_photopeak_rate_mode_scales_the_full_energy_peak() -> None:
    device = GR1Device("PP-1")
    device.set_rates([GammaLine(661.657, 1.0)], photopeak_cps=100.0, background=None)
    channels = np.arange(device.detector.n_channels)
    energies = device.detector.energy_keV(channels)
    in_peak = device.expected_cps[(energies > 600) & (energies < 700)].sum()
    # ≥ 90 % of the full-energy peak lies within ±50 keV (tail included); Compton adds a little.
    assert 90.0 < in_peak < 130.0


def test_lld_removes_low_channels_and_dead_time_loses_events_at_high_rate() -> None:
    device = GR1Device("LLD-1", seed=5, lld_channel=400)
    device.set_rates([GammaLine(661.657, 1.0)], source_cps=50_000.0)
    channels = proto.decode_reports(device.generate(0.2)).channels
    assert channels.size > 0 and channels.min() >= 400
    assert device.counters.below_lld > 0
    assert device.counters.lost_dead_time > 0


def test_live_time_correction_recovers_the_true_rate_under_dead_time() -> None:
    from services.sensor_czt.accumulator import Accumulator

    device = GR1Device("DT-1", seed=21, lld_channel=0)
    true_cps = device.set_rates([GammaLine(661.657, 1.0)], source_cps=30_000.0, background=None)
    acc = Accumulator(
        uas_id="u1",
        sensor_id="czt-DT-1",
        start_t_ns=0,
        energy_cal_keV=[0.0, 0.75],
        window_ns=1_000_000_000,
    )
    batches = []
    for step in range(1, 41):
        channels = proto.decode_reports(device.generate(0.05)).channels
        batches += acc.add(channels, step * 50_000_000 - 1)
    batches += acc.flush(2_000_000_000)
    counts = sum(b.gross_counts for b in batches)
    live = sum(b.live_time_s for b in batches)
    assert counts < 0.8 * true_cps * 2.0  # dead time visibly lost events (~23 % at 30 kcps)
    # n/L is the true-rate estimate; its relative sd is ~1/sqrt(n) (times 1/(1 − n·τ/T)).
    assert counts / live == pytest.approx(true_cps, rel=5 / np.sqrt(counts) / 0.7)


def test_settings_make_the_info_answer(emulator: EmulatedGR1) -> None:
    with GR1.open(str(emulator.socket_path)) as gr1:
        settings = gr1.read_settings()
    info = settings.sensor_info(uas_id="uas-1", t_ns=5, seq=0, device_path="/dev/hidraw0")
    assert (info.sensor_id, info.kind, info.model, info.n_channels) == (
        "czt-GR1A-0042",
        "czt",
        "GR1-A",
        4096,
    )
    assert info.energy_cal_keV == list(NOMINAL_ENERGY_CAL_KEV)
    assert info.lld_channel == 32 and info.firmware == "1.02"


def test_driver_defaults_agree_with_the_emulated_detector() -> None:
    det = gr1_czt()
    assert det.energy_cal_keV == NOMINAL_ENERGY_CAL_KEV
    assert det.fwhm_model_keV == NOMINAL_FWHM_MODEL_KEV


def test_server_closes_a_bad_hello_and_takes_output_reports_on_the_data_connection(
    emulator: EmulatedGR1,
) -> None:
    import socket

    bad = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    bad.settimeout(2.0)
    bad.connect(str(emulator.socket_path))
    bad.send(b"HELLO?")
    assert bad.recv(64) == b""  # closed by the emulator
    bad.close()
    transport = SeqpacketTransport(str(emulator.socket_path))
    try:
        transport._data.send(proto.encode_control(proto.Report.SET_GAIN, 99))  # a hidraw write()
        # No reply on the data connection, and no ordering against the control connection:
        # wait until the emulator has applied it (the driver itself sets via control requests).
        for _ in range(200):
            got = transport.get_report(ReportType.INPUT, proto.Report.GET_GAIN, 2)
            if got == bytes([0x82, 99]):
                break
            time.sleep(0.01)
        assert got == bytes([0x82, 99])
    finally:
        transport.close()
