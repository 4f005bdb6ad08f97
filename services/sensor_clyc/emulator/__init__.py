"""Emulated Bridgeport eMorpho with a CLYC crystal: same register protocol, same bytes.

- `model`: the CLYC pulse model (gamma lines + continuum, 3.2 MeVee neutrons, PSD, dead time).
- `capture`: pure capture generator and list-mode packer (tests, benchmark, `psd generate`).
- `device`: register file and list-mode engine, transport-free, time as an argument.
- `pty_device`: the device on a raw pty, opened by the driver like /dev/ttyUSB0.
"""

from services.sensor_clyc.emulator.capture import CaptureTruth, ListModePacker, generate_capture
from services.sensor_clyc.emulator.device import EmulatedEmorpho
from services.sensor_clyc.emulator.model import ClycModel, Events, EventSource
from services.sensor_clyc.emulator.pty_device import PtyEmorpho

__all__ = [
    "CaptureTruth",
    "ClycModel",
    "EmulatedEmorpho",
    "EventSource",
    "Events",
    "ListModePacker",
    "PtyEmorpho",
    "generate_capture",
]
