"""Air data and strength → activity → dose, against published values and the detector model."""

from __future__ import annotations

import math

import pytest

from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
from shared.localization.activity import (
    SPHERE_1M_CM2,
    activity_mbq,
    dose_rate_usv_h_per_mbq_at_1m,
)
from shared.localization.air import mu_per_m, mu_per_m_of_lines
from shared.spectra.library import load_library


def test_air_attenuation_at_the_usual_lines():
    assert mu_per_m(661.7) == pytest.approx(0.0093, rel=0.01)
    assert mu_per_m_of_lines(load_library().lines_of("Co60")) == pytest.approx(0.0067, rel=0.03)
    with pytest.raises(ValueError, match="outside the air table"):
        mu_per_m(5.0)


@pytest.mark.parametrize(
    ("nuclide", "published"),
    # H*(10) rate constants, µSv·m²/(MBq·h), for a bare point source (primary photons):
    # Cs-137 (with Ba-137m) 0.092 and Co-60 0.35 (e.g. the tables of ICRP 74-based constants
    # used in radiation protection handbooks; they agree within ~3 %).
    [("Cs137", 0.092), ("Co60", 0.35)],
)
def test_dose_constant_matches_published(nuclide, published):
    lines = load_library().lines_of(nuclide)
    assert dose_rate_usv_h_per_mbq_at_1m(lines) == pytest.approx(published, rel=0.05)


def test_activity_inverts_the_spectrum_model():
    # 1 GBq of Cs-137 at 1 m: the emulators' spectrum model gives the gross CZT rate from the
    # photons on the 1 cm² face; activity_mbq with that model's counts per incident photon
    # must give 1000 MBq back (checks the geometry: 4π r², the face area, MBq).
    det = gr1_czt()
    lines = load_library().lines_of("Cs137")
    incident = [GammaLine(e, 1e9 * i / SPHERE_1M_CM2) for e, i in lines]
    gross_cps = expected_spectrum(det, incident).total_rate_cps
    assert math.isfinite(gross_cps) and gross_cps > 0
    per_photon = {e: expected_spectrum(det, [GammaLine(e, 1.0)]).total_rate_cps for e, _ in lines}
    assert activity_mbq(gross_cps, lines, per_photon.__getitem__) == pytest.approx(1000.0, 1e-9)
    # The bare interaction probability counts 4 % more than the spectrum keeps in its channels.
    assert activity_mbq(gross_cps, lines, det.efficiency_at) == pytest.approx(1000.0, rel=0.05)
