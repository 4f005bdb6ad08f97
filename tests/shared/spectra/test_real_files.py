"""The measured spectra in ../shared/data/spectra give the right nuclides."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from shared.spectra import analyze, read_spectrum

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "spectra"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"no real spectra at {DATA}")


def _names(name: str) -> list[str]:
    return [n.name for n in analyze(read_spectrum(DATA / name)).nuclides]


def test_ba133_hpge_portal_gives_ba133_first() -> None:
    assert _names("interspec_ba133_source_640s_HPGe.n42")[0] == "Ba133"


def test_background_gives_no_threat_but_norm() -> None:
    result = analyze(read_spectrum(DATA / "interspec_background_HPGe.n42"))
    assert result.nuclides and all(n.is_norm for n in result.nuclides)
    assert {"K40", "Ra226", "Th232"} <= {n.name for n in result.nuclides}


def test_simulated_background_gives_no_threat() -> None:
    result = analyze(read_spectrum(DATA / "becquerel_sim_spec.spe"))
    assert all(n.is_norm for n in result.nuclides)


def test_mn56_first() -> None:
    assert _names("specutils_Mn56_DetX_Shielded_HPGe.n42")[0] == "Mn56"


def test_csi_cs_ba_gives_both() -> None:
    assert {"Cs137", "Ba133"} <= set(_names("becquerel_SGM102432_D3S_CsI_Ba133_Cs137.spe"))


def test_csi_gives_cs137() -> None:
    assert "Cs137" in _names("becquerel_SGM102432_D3S_CsI_Ba133_Cs137.spe")


def _interspec_peaks(path: Path) -> list[tuple[float, float, float, float]]:
    """(centroid keV, FWHM keV, area, area unc) of the peaks InterSpec fitted and embedded."""
    text = path.read_text()
    out = []
    for block in re.findall(r"<Peak [^>]*>(.*?)</Peak>", text, re.S):

        def val(tag: str, b: str = block) -> list[float]:
            return [float(v) for v in re.search(rf"<{tag}[^>]*>([^<]*)<", b).group(1).split()]

        out.append((val("Centroid")[0], 2.3548 * val("Width")[0], *val("Amplitude")[:2]))
    return out


def test_mn56_peaks_agree_with_interspec_fit() -> None:
    path = DATA / "specutils_Mn56_DetX_Shielded_HPGe.n42"
    truth = _interspec_peaks(path)
    assert len(truth) > 20
    peaks = analyze(read_spectrum(path)).peaks
    energies = np.array([p.energy_keV for p in peaks])
    found = 0
    for centroid, fwhm, area, area_unc in truth:
        i = int(np.argmin(np.abs(energies - centroid)))
        if abs(energies[i] - centroid) > 0.5 * fwhm:
            continue
        found += 1
        p = peaks[i]
        assert abs(p.energy_keV - centroid) <= 0.1 * fwhm, (centroid, p.energy_keV)
        assert abs(p.net_area - area) <= 2.0 * np.hypot(p.net_area_unc, area_unc), (centroid, p)
    assert found >= 0.75 * len(truth)
