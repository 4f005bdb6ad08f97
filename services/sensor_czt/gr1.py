"""Kromek GR1 / GR1-A driver: settings through control reports, events from input reports.

The driver holds a `HidTransport` and never asks whether it is hidraw or the emulator. Report
types follow Kromek's SDK (sets as HID output reports, gets as input-report requests); pass
`set_type=get_type=ReportType.FEATURE` for firmware that wants feature reports (the protocol notes
in docs/design.md §3 call them "feature reports"; no public source confirms which, see docs/czt.md).

The SDK takes serial and firmware from the USB descriptors rather than the device's 0x88/0x8A
reports; so does `read_settings` when the hot-plug event supplied them (`usb_serial`,
`usb_bcd_device`), and it falls back to the reports otherwise.

Typical use (the `sensor_czt` service)::

    gr1 = GR1.open(event.devnode, usb_serial=event.serial, usb_bcd_device=event.bcd_device)
    settings = gr1.read_settings()
    acc = Accumulator(uas_id=..., sensor_id=sensor_id("czt", settings.serial), ...)
    async for batch in gr1.stream():          # raises DeviceGone on unplug
        for counts in acc.add(batch.events.channels, batch.t_ns, batch.events.counters.rejected):
            publish(counts)
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

from services.sensor_czt.accumulator import Accumulator, Roi, default_rois
from shared.devices.gr1 import protocol as proto
from shared.devices.gr1.hid import (
    DeviceGone,
    HidDeviceInfo,
    HidTransport,
    ReportError,
    ReportType,
    open_transport,
)
from shared.ids import sensor_id
from shared.messages import SensorInfo

__all__ = [
    "GR1",
    "NOMINAL_ENERGY_CAL_KEV",
    "NOMINAL_FWHM_MODEL_KEV",
    "Accumulator",
    "DeviceGone",
    "EventBatch",
    "GR1Settings",
    "NotAGR1Error",
    "Roi",
    "default_rois",
]


class NotAGR1Error(ValueError):
    """The opened HID device is not a GR1 / GR1-A."""


NOMINAL_ENERGY_CAL_KEV = (0.0, 0.75)
"""E(ch) = 0.75 keV · ch: 30 keV–3 MeV over 4096 channels; replace with a measured calibration."""
NOMINAL_FWHM_MODEL_KEV = (16.0, 0.06, 2.0e-4)
"""FWHM(E) = √(a + bE + cE²): 1.8 % at 662 keV (GR1-A spec: < 2 %); the emulator uses the same."""


@dataclass(frozen=True)
class GR1Settings:
    """What the device says about itself and its analogue settings."""

    model: str
    serial: str
    firmware: str
    gain: int
    bias: int
    lld_channel: int

    def sensor_info(
        self,
        *,
        uas_id: str,
        t_ns: int,
        seq: int,
        device_path: str,
        plugged_t_ns: int = 0,
        energy_cal_keV: Sequence[float] = NOMINAL_ENERGY_CAL_KEV,
        fwhm_model_keV: Sequence[float] = NOMINAL_FWHM_MODEL_KEV,
    ) -> SensorInfo:
        """The `info` queryable's answer. Gain and bias are the raw device bytes (the mapping
        to volts is not public), so `bias_v` carries the raw bias value."""
        return SensorInfo(
            t_ns=t_ns,
            seq=seq,
            uas_id=uas_id,
            sensor_id=sensor_id("czt", self.serial),
            kind="czt",
            model=self.model,
            serial=self.serial,
            firmware=self.firmware,
            n_channels=proto.N_CHANNELS,
            energy_cal_keV=list(energy_cal_keV),
            fwhm_model_keV=list(fwhm_model_keV),
            gain=float(self.gain),
            bias_v=float(self.bias),
            lld_channel=self.lld_channel,
            device_path=device_path,
            plugged_t_ns=plugged_t_ns,
        )


@dataclass
class EventBatch:
    """The events of one wake-up of the reader, stamped with the host time they were read."""

    t_ns: int
    events: proto.DecodedEvents
    reports: int


class GR1:
    """One open GR1 / GR1-A."""

    def __init__(
        self,
        transport: HidTransport,
        *,
        set_type: ReportType = ReportType.OUTPUT,
        get_type: ReportType = ReportType.INPUT,
        usb_serial: str | None = None,
        usb_bcd_device: int | None = None,
        clock_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.transport = transport
        self.set_type = set_type
        self.get_type = get_type
        self.usb_serial = usb_serial or None
        self.usb_bcd_device = usb_bcd_device
        self.counters = proto.DecodeCounters()
        self._clock_ns = clock_ns
        self.info: HidDeviceInfo = transport.device_info()
        if self.info.vendor_id != proto.VENDOR_ID or self.info.product_id not in proto.MODELS:
            raise NotAGR1Error(
                f"{transport.path}: vendor 0x{self.info.vendor_id:04X} product "
                f"0x{self.info.product_id:04X} is not a Kromek GR1 / GR1-A"
            )

    @classmethod
    def open(cls, devnode: str, **kwargs: object) -> GR1:
        """Open `devnode` (hidraw node or emulator socket) and check it is a GR1."""
        transport = open_transport(devnode)
        try:
            return cls(transport, **kwargs)  # type: ignore[arg-type]
        except BaseException:
            transport.close()
            raise

    @property
    def model(self) -> str:
        return proto.MODELS[self.info.product_id]

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> GR1:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- control reports -----------------------------------------------------------------

    def _get(self, report_id: int) -> int | str:
        length = proto.CONTROL_REPORTS[report_id].length
        raw = self.transport.get_report(self.get_type, report_id, length)
        return proto.decode_control(raw, expect_id=report_id)[1]

    def _set(self, report_id: int, value: int) -> None:
        self.transport.set_report(self.set_type, proto.encode_control(report_id, value))

    def read_gain(self) -> int:
        return int(self._get(proto.Report.GET_GAIN))

    def read_bias(self) -> int:
        return int(self._get(proto.Report.GET_BIAS))

    def read_lld(self) -> int:
        return int(self._get(proto.Report.GET_LLD))

    def read_serial(self) -> str:
        return str(self._get(proto.Report.GET_SERIAL))

    def read_firmware(self) -> str:
        return proto.firmware_text(int(self._get(proto.Report.GET_FIRMWARE)))

    def read_settings(self) -> GR1Settings:
        serial = self.usb_serial or self.read_serial()
        firmware = (
            proto.firmware_text(self.usb_bcd_device)
            if self.usb_bcd_device is not None
            else self.read_firmware()
        )
        return GR1Settings(
            model=self.model,
            serial=serial,
            firmware=firmware,
            gain=self.read_gain(),
            bias=self.read_bias(),
            lld_channel=self.read_lld(),
        )

    def set_gain(self, gain: int) -> None:
        self._set(proto.Report.SET_GAIN, gain)

    def set_bias(self, bias: int) -> None:
        self._set(proto.Report.SET_BIAS, bias)

    def set_lld(self, channel: int) -> None:
        """Set the LLD channel: report 0x09, or the legacy 0x01 (channel << 4) if refused.

        The same fallback as the SDK's `DeviceBase::SetLLD` (older firmware lacks 0x09).
        """
        try:
            self._set(proto.Report.SET_LLD, channel)
        except ReportError:
            self._set(proto.Report.SET_LLD_LEGACY, channel)

    # --- events --------------------------------------------------------------------------

    def fileno(self) -> int:
        """Readable when input reports are pending (for `loop.add_reader`)."""
        return self.transport.fileno()

    def read_reports(self, max_reports: int = 4096) -> list[bytes]:
        """Every pending input report, undecoded; raises `DeviceGone` when the device vanished.

        For readers that decode many reads at once (`decode`): numpy's fixed cost per call is
        most of the price of decoding the one or two reports a read holds at field rates.
        """
        return self.transport.read_reports(max_reports)

    def decode(self, reports: list[bytes]) -> proto.DecodedEvents:
        """Decode reports from `read_reports` (any number of reads joined), counted in totals."""
        decoded = proto.decode_reports(reports)
        self.counters.add(decoded.counters)
        return decoded

    def read_events(self, max_reports: int = 4096) -> tuple[proto.DecodedEvents, int]:
        """Decode every pending input report; (events, number of reports read)."""
        reports = self.read_reports(max_reports)
        return self.decode(reports), len(reports)

    async def stream(self) -> AsyncIterator[EventBatch]:
        """Event batches as reports arrive; raises `DeviceGone` when the device vanishes."""
        loop = asyncio.get_running_loop()
        ready = asyncio.Event()
        fd = self.transport.fileno()
        loop.add_reader(fd, ready.set)
        try:
            while True:
                await ready.wait()
                ready.clear()
                t_ns = self._clock_ns()
                decoded, n_reports = self.read_events()
                if n_reports:
                    yield EventBatch(t_ns=t_ns, events=decoded, reports=n_reports)
        finally:
            loop.remove_reader(fd)
