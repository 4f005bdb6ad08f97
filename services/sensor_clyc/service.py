"""CLYC gamma-neutron sensor on a Bridgeport eMorpho.

The hot-swap service of the drone's CLYC detector (`radswarm sensor clyc`, flags in
`services/commands/sensor.py`, settings in `ClycConfig`). It runs all the time; each eMorpho
that appears (udev, or a descriptor in the emulator's device directory) becomes
`rs/{f}/uas/{u}/sensor/clyc-{serial}` with its `info`, `counts` (every window), `spectrum` and
`psd` (every spectrum period) and `peaks` (sliding window) until it is unplugged. The wiring is
`sensor.EmorphoSensor`, the data path `pipeline.ClycPipeline`.
"""

from __future__ import annotations

import sys

from services.sensor_clyc.config import ClycConfig
from services.sensor_clyc.sensor import EmorphoSensor
from shared.device_events import DirectorySource, HotplugSource, UdevSource
from shared.log import setup_logging
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.plug_sessions import HotSwap


class ClycService:
    """One plug session per eMorpho that appears, on the source the config names."""

    def __init__(self, config: ClycConfig) -> None:
        self.config = config
        self.source: HotplugSource = (
            DirectorySource(config.devices) if config.devices else UdevSource(("tty",))
        )
        self.driver = EmorphoSensor(config.sensor_config())

    async def main(self, runtime: ServiceRuntime) -> None:
        """The service's main coroutine: plug sessions until the runtime stops."""
        c = self.config
        await HotSwap(runtime, c.fleet, c.uas, self.source, self.driver).run()


def run(config: ClycConfig) -> int:
    """Run the service until SIGTERM/SIGINT; 0 on a clean stop, 1 on failure, 2 when the
    recording file cannot be opened."""
    if config.record is not None:
        try:
            open(config.record, "ab").close()  # fail now, not at the first plug
        except OSError as error:
            print(f"radswarm sensor clyc: --record {config.record}: {error}", file=sys.stderr)
            return 2
    setup_logging("sensor-clyc", config.uas, config.log_level)
    identity = ServiceIdentity("sensor-clyc", config.fleet, config.uas)
    return run_event_loop(serve(identity, ClycService(config).main, router=config.router))
