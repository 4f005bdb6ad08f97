"""CZT gamma spectrometer (Kromek GR1 / GR1-A) over hidraw.

The hot-swap service of the drone's CZT spectrometer (`radswarm sensor czt`, flags in
`services/commands/sensor.py`, settings in `CztConfig`). It waits for a GR1 (udev, or the
emulator's device directory), and while one is plugged publishes 10 Hz `counts`, a `spectrum`
every period and `peaks` from a sliding window; it withdraws the sensor's token at unplug.
Thin wiring: the work is in `driver.py` (plug sessions), `accumulator.py` and `peaks.py` (pure).
"""

from __future__ import annotations

from services.sensor_czt.config import CztConfig
from services.sensor_czt.driver import GR1Driver
from shared.device_events import DirectorySource, HotplugSource, UdevSource
from shared.log import setup_logging
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.plug_sessions import HotSwap


class CztService:
    """One plug session per GR1 that appears, on the source the config names."""

    def __init__(self, config: CztConfig) -> None:
        self.config = config
        self.source: HotplugSource = (
            DirectorySource(config.devices) if config.devices else UdevSource(("hidraw",))
        )
        self.driver = GR1Driver(config.driver_config())

    async def main(self, runtime: ServiceRuntime) -> None:
        """The service's main coroutine: plug sessions until the runtime stops."""
        c = self.config
        await HotSwap(runtime, c.fleet, c.uas, self.source, self.driver).run()


def run(config: CztConfig) -> int:
    """Run the service until SIGTERM/SIGINT; exit code 0 on a clean stop."""
    setup_logging("sensor-czt", config.uas, config.log_level)
    identity = ServiceIdentity("sensor-czt", config.fleet, config.uas)
    return run_event_loop(serve(identity, CztService(config).main, router=config.router))
