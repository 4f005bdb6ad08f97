"""An emulated Kromek GR1 for the laptop fleet: same reports, same hot-plug events.

`EmulatedGR1` is what the world process holds per drone: `plug()` starts the device socket and
publishes its hot-plug descriptor, `set_rates(...)` follows the radiation field, `unplug()`
withdraws the descriptor and closes the socket (an open driver gets `DeviceGone`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from services.sim.emulators.gr1.device import (
    DEFAULT_BACKGROUND,
    ControlRefused,
    DeviceCounters,
    GR1Device,
    nonparalyzable_keep,
)
from services.sim.emulators.gr1.server import EmulatorServer
from services.sim.gamma_response import Background, DetectorResponse, GammaLine
from shared.device_events import DeviceDescriptor, remove_descriptor, write_descriptor
from shared.devices.gr1 import protocol as proto
from shared.ids import sensor_id

__all__ = [
    "ControlRefused",
    "DeviceCounters",
    "EmulatedGR1",
    "EmulatorServer",
    "GR1Device",
    "nonparalyzable_keep",
]


class EmulatedGR1:
    """One emulated GR1: device state, its socket server and its hot-plug descriptor."""

    def __init__(
        self,
        serial: str,
        *,
        device_dir: str | Path,
        socket_dir: str | Path | None = None,
        product_id: int = proto.PRODUCT_GR1A,
        seed: int = 0,
        detector: DetectorResponse | None = None,
        tick_s: float = 0.005,
    ) -> None:
        self.device = GR1Device(serial, product_id=product_id, seed=seed, detector=detector)
        self.device_dir = Path(device_dir)
        sock_dir = Path(socket_dir) if socket_dir is not None else self.device_dir
        name = sensor_id("czt", serial)  # file-name safe whatever the serial holds
        self.socket_path = sock_dir / f"{name}.sock"
        self.descriptor_name = name
        self._tick_s = tick_s
        self._server: EmulatorServer | None = None

    @property
    def plugged(self) -> bool:
        return self._server is not None

    def descriptor(self) -> DeviceDescriptor:
        return DeviceDescriptor(
            devnode=str(self.socket_path),
            subsystem="hidraw",
            vendor_id=self.device.vendor_id,
            product_id=self.device.product_id,
            serial=self.device.serial,
            bcd_device=self.device.firmware_bcd,
            model=self.device.model,
        )

    def plug(self) -> None:
        """Start serving, then announce the device (the node exists before the event)."""
        if self._server is not None:
            return
        self.socket_path.parent.mkdir(parents=True, exist_ok=True)
        server = EmulatorServer(self.device, self.socket_path, tick_s=self._tick_s)
        server.start()
        self._server = server
        write_descriptor(self.device_dir, self.descriptor_name, self.descriptor())

    def unplug(self) -> None:
        """Withdraw the descriptor and close the device: readers see it vanish."""
        if self._server is None:
            return
        remove_descriptor(self.device_dir, self.descriptor_name)
        self._server.stop()
        self._server = None

    def set_rates(
        self,
        lines: Sequence[GammaLine] = (),
        *,
        source_cps: float | None = None,
        photopeak_cps: float | None = None,
        background: Background | None = DEFAULT_BACKGROUND,
    ) -> float:
        """Thread-safe `GR1Device.set_rates` (see there); returns the expected detected rate."""
        if self._server is None:
            return self.device.set_rates(
                lines, source_cps=source_cps, photopeak_cps=photopeak_cps, background=background
            )
        with self._server.lock:
            return self.device.set_rates(
                lines, source_cps=source_cps, photopeak_cps=photopeak_cps, background=background
            )

    @property
    def dropped_reports(self) -> int:
        return self._server.dropped_reports if self._server is not None else 0
