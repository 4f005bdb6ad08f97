"""Emulated Bridgeport eMorpho with a CLYC crystal: same register protocol, same bytes.

- `model`: the CLYC pulse model (gamma lines + continuum, 3.2 MeVee neutrons, PSD, dead time).
- `capture`: pure capture generator and list-mode packer (tests, benchmark, `psd generate`).
- `device`: register file and list-mode engine, transport-free, time as an argument.
- `pty_device`: the device on a raw pty, opened by the driver like /dev/ttyUSB0.
"""

from services.sim.emulators.emorpho.capture import CaptureTruth, ListModePacker, generate_capture
from services.sim.emulators.emorpho.device import EmulatedEmorpho
from services.sim.emulators.emorpho.model import ClycModel, Events, EventSource
from services.sim.emulators.emorpho.pty_device import PtyEmorpho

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
