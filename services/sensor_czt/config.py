"""`CztConfig`: everything `radswarm sensor czt` (or `[sensor.czt]`) sets, validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from services.sensor_czt.accumulator import DEFAULT_ROI_LINES_KEV
from services.sensor_czt.driver import DriverConfig
from shared.devices.gr1.protocol import MIN_LLD_CHANNEL, N_CHANNELS
from shared.service_config import OnboardConfig, Roi, Seconds, check_rois, invalid


class CztConfig(OnboardConfig, frozen=True):
    """The CZT service: where devices come from and how each plug session runs."""

    devices: str | None = None
    """The emulator's device directory instead of udev."""
    window_s: Seconds = 0.1
    spectrum_period_s: Seconds = 5.0
    peaks_window_s: Seconds = 30.0
    roi: tuple[Roi, ...] | None = None
    """None: the default set (am241_60, cs137_662, co60_1173, co60_1332, k40_1461)."""
    gain: Annotated[int, msgspec.Meta(ge=0, le=255)] | None = None
    lld: Annotated[int, msgspec.Meta(ge=MIN_LLD_CHANNEL, lt=N_CHANNELS)] | None = None
    serial_glob: Annotated[str, msgspec.Meta(min_length=1, max_length=256)] = "*"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.001 <= self.window_s <= 60.0:
            raise invalid("window_s", f"count window {self.window_s} s must be in [0.001, 60]")
        if self.spectrum_period_s < self.window_s:
            raise invalid(
                "spectrum_period_s", "the spectrum period must be at least one count window"
            )
        if self.peaks_window_s < self.spectrum_period_s:
            raise invalid("peaks_window_s", "the peak window must be at least one spectrum period")
        check_rois(self.roi)

    def driver_config(self) -> DriverConfig:
        """What each plug session runs with (times in integer ns)."""
        return DriverConfig(
            window_ns=round(self.window_s * 1e9),
            spectrum_period_ns=round(self.spectrum_period_s * 1e9),
            peaks_window_s=self.peaks_window_s,
            roi_lines_keV=self.roi if self.roi is not None else DEFAULT_ROI_LINES_KEV,
            gain=self.gain,
            lld_channel=self.lld,
            serial_glob=self.serial_glob,
        )
