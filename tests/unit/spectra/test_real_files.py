"""The measured spectra in ../shared/data/spectra give the right nuclides."""

from __future__ import annotations

from pathlib import Path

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


@pytest.mark.xfail(strict=True, reason="known gap: Ba-133 blob at CsI resolution goes to Ra-226")
def test_csi_cs_ba_gives_both() -> None:
    assert {"Cs137", "Ba133"} <= set(_names("becquerel_SGM102432_D3S_CsI_Ba133_Cs137.spe"))


def test_csi_gives_cs137() -> None:
    assert "Cs137" in _names("becquerel_SGM102432_D3S_CsI_Ba133_Cs137.spe")
