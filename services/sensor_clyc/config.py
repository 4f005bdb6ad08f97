"""`ClycConfig`: everything `radswarm sensor clyc` (or `[sensor.clyc]`) sets, validated once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import msgspec

from services.sensor_clyc.pipeline import DEFAULT_ROI_LINES_KEV, PipelineConfig
from services.sensor_clyc.sensor import ClycServiceConfig
from shared.service_config import OnboardConfig, Roi, Seconds, check_rois, invalid


class ClycConfig(OnboardConfig, frozen=True):
    """The CLYC service: where devices come from and how each plug session runs."""

    devices: str | None = None
    """The emulator's device directory instead of udev."""
    kev_per_bin: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] | None = None
    """Energy gain; None: the device's, else PSD self-calibration."""
    record: Annotated[str, msgspec.Meta(min_length=1)] | None = None
    """Append the raw list-mode buffers, exactly as read, to this file."""
    window_s: Seconds = 0.1
    spectrum_period_s: Seconds = 5.0
    peaks_window_s: Seconds = 30.0
    roi: tuple[Roi, ...] | None = None
    """None: the default set (as the CZT service's)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.spectrum_period_s < self.window_s:
            raise invalid(
                "spectrum_period_s",
                f"the spectrum period ({self.spectrum_period_s} s) must be at least "
                f"the count window ({self.window_s} s)",
            )
        if self.peaks_window_s < self.spectrum_period_s:
            raise invalid(
                "peaks_window_s",
                f"the peaks window ({self.peaks_window_s} s) must be at least "
                f"the spectrum period ({self.spectrum_period_s} s)",
            )
        check_rois(self.roi)

    def pipeline(self) -> PipelineConfig:
        """The cadence and calibration of every plug session."""
        return PipelineConfig(
            window_s=self.window_s,
            spectrum_period_s=self.spectrum_period_s,
            peaks_window_s=self.peaks_window_s,
            kev_per_bin=self.kev_per_bin,
            roi_lines_keV=self.roi if self.roi is not None else DEFAULT_ROI_LINES_KEV,
        )

    def sensor_config(self) -> ClycServiceConfig:
        """What `EmorphoSensor` runs every plug session with."""
        record = Path(self.record) if self.record is not None else None
        return ClycServiceConfig(pipeline=self.pipeline(), record_path=record)
