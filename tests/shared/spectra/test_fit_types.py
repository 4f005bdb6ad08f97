"""The fit hands out plain Python numbers: services encode peaks with msgspec, which refuses
numpy scalars (a numpy float in a peak report once stopped all peak publishing)."""

from __future__ import annotations

import dataclasses

from shared.spectra import analyze, fit_peaks, search_peaks
from shared.spectra.synthetic import reference_czt_spectrum


def _plain(value: object, path: str) -> list[str]:
    """Paths below ``value`` whose leaves are not exactly int, float, str, bool or None."""
    if isinstance(value, dict):
        return [bad for k, v in value.items() for bad in _plain(v, f"{path}.{k}")]
    if isinstance(value, list | tuple):
        return [bad for i, v in enumerate(value) for bad in _plain(v, f"{path}[{i}]")]
    ok = type(value) in (int, float, str, bool, type(None))
    return [] if ok else [f"{path}: {type(value).__name__}"]


def test_fitted_peaks_hold_python_numbers() -> None:
    sp, _ = reference_czt_spectrum()
    peaks = fit_peaks(sp.counts, search_peaks(sp), sp.calibration)
    assert len(peaks) >= 3
    for i, peak in enumerate(peaks):
        fields = {f.name: getattr(peak, f.name) for f in dataclasses.fields(peak)}
        assert not _plain(fields, f"peaks[{i}]")
        assert not _plain(peak.to_dict(), f"peaks[{i}].to_dict()")


def test_analysis_dict_is_plain_json() -> None:
    sp, preset = reference_czt_spectrum()
    result = analyze(sp, preset)
    assert [n.name for n in result.nuclides][:3] == ["Co60", "Cs137", "K40"]
    assert not _plain(result.to_dict(), "$")
