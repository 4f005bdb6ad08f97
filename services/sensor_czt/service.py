"""CZT gamma spectrometer (Kromek GR1 / GR1-A) over hidraw.

The hot-swap service of the drone's CZT spectrometer (`radswarm sensor czt`, flags in
`services/commands/sensor.py`, settings in `CztConfig`). It waits for a GR1 (udev, or the
emulator's device directory), and while one is plugged publishes 10 Hz `counts`, a `spectrum`
every period and `peaks` from a sliding window; it withdraws the sensor's token at unplug.
Thin wiring: the work is in `driver.py` (plug sessions), `accumulator.py` and `peaks.py` (pure).
"""

from __future__ import annotations

import asyncio
import logging

from services.sensor_czt.config import CztConfig
from services.sensor_czt.driver import GR1Driver
from services.sensor_czt.roi_set import ConfirmedIdentifications, RoiSet
from shared import keys
from shared.device_events import DirectorySource, HotplugSource, UdevSource
from shared.log import setup_logging
from shared.mesh.bridge import Subscription
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import PeakReport
from shared.plug_sessions import HotSwap

log = logging.getLogger(__name__)

MIN_CONFIDENCE = 0.5
"""An identification adds ROIs from this confidence on: an early, low-statistics guess (a
Cs-137 Compton edge read as Be-7's 478 keV line) should not add a channel to every drone."""


class CztService:
    """One plug session per GR1 that appears, on the source the config names."""

    def __init__(self, config: CztConfig) -> None:
        self.config = config
        self.source: HotplugSource = (
            DirectorySource(config.devices) if config.devices else UdevSource(("hidraw",))
        )
        driver_config = config.driver_config()
        self.rois = RoiSet(driver_config.roi_lines_keV)
        self.confirmed = ConfirmedIdentifications()
        self.driver = GR1Driver(driver_config, rois=self.rois)

    async def main(self, runtime: ServiceRuntime) -> None:
        """The service's main coroutine: plug sessions (and the fleet's identifications, which
        grow the ROI set) until the runtime stops."""
        c = self.config
        peaks = runtime.subscribe(keys.sensor_peaks(c.fleet, keys.ANY, keys.ANY), PeakReport)
        async with asyncio.TaskGroup() as group:
            group.create_task(self.follow_identifications(runtime, peaks))
            await HotSwap(runtime, c.fleet, c.uas, self.source, self.driver).run()

    async def follow_identifications(
        self, runtime: ServiceRuntime, peaks: Subscription[PeakReport]
    ) -> None:
        """Add the main lines of every nuclide a fleet member's CZT identifies with a confidence
        of at least MIN_CONFIDENCE in two successive reports (`roi_set.py`)."""
        async for received in peaks:
            report = received.message
            confident = frozenset(n.name for n in report.nuclides if n.confidence >= MIN_CONFIDENCE)
            for name in sorted(self.confirmed.confirm(report.sensor_id, confident)):
                self.add_nuclide(runtime, name, report.uas_id)

    def add_nuclide(self, runtime: ServiceRuntime, nuclide: str, found_by: str) -> None:
        try:
            added = self.rois.add_nuclide(nuclide)
        except KeyError:
            runtime.count("czt_roi_unknown_nuclide")
            fields = {"nuclide": nuclide, "uas": found_by}
            log.warning("identified nuclide not in the line library", extra={"fields": fields})
            return
        except ValueError as full:
            runtime.count("czt_roi_set_full")
            log.warning("ROI set full", extra={"fields": {"nuclide": nuclide, "reason": str(full)}})
            return
        if added:
            runtime.count("czt_rois_added", len(added))
            fields = {"nuclide": nuclide, "uas": found_by, "rois": added}
            log.info("ROIs added", extra={"fields": fields})


def run(config: CztConfig) -> int:
    """Run the service until SIGTERM/SIGINT; exit code 0 on a clean stop."""
    setup_logging("sensor-czt", config.uas, config.log_level)
    identity = ServiceIdentity("sensor-czt", config.fleet, config.uas)
    return run_event_loop(serve(identity, CztService(config).main, router=config.router))
