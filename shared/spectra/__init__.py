"""Onboard gamma-spectrum analysis: pure numpy (no scipy: memory), no I/O in the algorithms.

The stable API the sensor services and the CLI use::

    from shared.spectra import read_spectrum, analyze
    analysis = analyze(read_spectrum(path), detector="czt")
    analysis.to_dict()   # {"live_time_s", "peaks": [...], "nuclides": [...], ...}

See docs/spectra.md for the algorithms and their references.
"""

from shared.spectra.analysis import Analysis, analyze, estimate_resolution, search_peaks
from shared.spectra.autocal import auto_calibrate
from shared.spectra.currie import CurrieResult, currie_limits
from shared.spectra.drift import GainCorrection, GainDriftTracker, estimate_gain
from shared.spectra.fit import FittedPeak, fit_peaks
from shared.spectra.identify import Identification, NuclideMatch, identify
from shared.spectra.io import GeoPosition, SpectrumFileError, read_spectrum, write_n42
from shared.spectra.library import LineLibrary, load_library
from shared.spectra.model import EnergyCalibration, ResolutionModel, Spectrum
from shared.spectra.presets import PRESETS, DetectorPreset, get_preset
from shared.spectra.search import Candidates

__all__ = [
    "PRESETS",
    "Analysis",
    "Candidates",
    "CurrieResult",
    "DetectorPreset",
    "EnergyCalibration",
    "FittedPeak",
    "GainCorrection",
    "GainDriftTracker",
    "GeoPosition",
    "Identification",
    "LineLibrary",
    "NuclideMatch",
    "ResolutionModel",
    "Spectrum",
    "SpectrumFileError",
    "analyze",
    "auto_calibrate",
    "currie_limits",
    "estimate_gain",
    "estimate_resolution",
    "fit_peaks",
    "get_preset",
    "identify",
    "load_library",
    "read_spectrum",
    "search_peaks",
    "write_n42",
]
