"""The identification's rules as named numbers, each with the reason for its value.

Shared by the labels, the NORM fit, the scoring and the claims, so that a rule such as "a
peak agrees with a prediction within ×4" is one number in one place.
"""

from __future__ import annotations

# --- matching a line to a peak -------------------------------------------------------------

MATCH_HALF_FWHM = 0.5
"""A line matches a peak within half a FWHM (plus the calibration error)..."""
MATCH_MAX_FWHM = 1.5
"""...but never farther than 1.5 FWHM, however loose the calibration (an estimated one
allows 2 %, 20 keV at 1 MeV)."""
CENTROID_UNC_FACTOR = 2.0
"""The match window widens by this many standard uncertainties of the peak's centroid."""

# --- expected response of a line -----------------------------------------------------------

XRAY_RESPONSE_WEIGHT = 0.3
"""X-ray lines count with 0.3 of their tabulated yield × efficiency: housings, shields and
encapsulations absorb them, so their yield at the crystal is unreliable."""
LOW_GAMMA_KEV = 100.0
"""Below this a missing gamma line costs only ``LOW_GAMMA_MISS_WEIGHT`` of its share: a few
mm of steel or a source's own capsule absorb a quarter to most of it (Ba-133 81 keV on a CsI
unit's LLD hump, U-235 84 keV under the Compton edge of its 185.7 keV line), and the
continuum there is the least certain (LLD hump, edges of strong lines)."""
LOW_GAMMA_MISS_WEIGHT = 0.3
SHIELDED_KEV = 200.0
"""A missing line below this and below every seen line of its nuclide may have been
shielded away (a shield absorbs low energies first): it costs only
``SHIELDED_MISS_WEIGHT`` of its share (Ba-133 behind 2 cm of steel keeps 356 keV and loses
81 keV)."""
SHIELDED_MISS_WEIGHT = 0.1
SHIELD_PROOF_SIGMA = 5.0
"""Only a line seen on a peak of at least 5σ shows that the shield (if any) lets its energy
through: a spectrum of thousands of channels holds chance peaks at the 3.5σ search
threshold, and a shield leaves weak low lines. A line below ``SHIELDED_KEV`` and below the
nuclide's lowest line so seen, seen only on a weaker peak, is what a shield leaves: it does
not set the activity scale, and the part of its response its peak does not show costs only
``SHIELDED_MISS_WEIGHT``, as if it were missing (a 3.8σ chance peak on Ba-133's 53 keV
behind 2 cm of steel pulled the activity to a third and denied the 81 keV line the rule)."""
STRONG_LINE_SHARE = 0.3
"""A line is one of its nuclide's strong lines at ≥ 0.3 of the nuclide's strongest response
in the usable range."""
HIDE_WINDOW_FWHM = 1.5
"""A missing line can hide in a peak within 1.5 FWHM of it..."""
HIDE_MIN_SHARE = 0.5
"""...that holds at least half the area the hypothesis predicts for the line."""

# --- agreement of areas --------------------------------------------------------------------

AREA_AGREEMENT = 4.0
"""A peak's area and a prediction agree within this factor: the presets' efficiency curves
are generic shapes, not calibrations. Full credit in the scoring, the whole peak claimed, a
NORM fit's peak that holds more carries a source."""
XRAY_AREA_AGREEMENT = 10.0
"""Peaks made only of x-rays agree within ×10: tabulated yields and a generic low-energy
efficiency (housings, encapsulation) are too rough for more."""

# --- evidence, confidence, ranking ---------------------------------------------------------

EVIDENCE_SIGMA2 = 36.0
"""evidence = 1 − exp(−S²/36) for the significance S of the part of the peaks a hypothesis
accounts for: 0.5 at S ≈ 5, 0.99 at S = 13."""
XRAY_ONLY_FACTOR = 0.5
"""A nuclide seen through x-rays only keeps half its confidence."""
ANNIHILATION_ONLY_FACTOR = (0.2, 0.5)
"""A nuclide seen only through 511 keV (any β+ emitter; also pair production and cosmic
background) keeps 0.2 of its confidence, rising to 0.5 for a very strong peak..."""
ANNIHILATION_SIGMA = (20.0, 60.0)
"""...linearly in the evidence's significance S between these two values."""
ACCOUNTED_FULL_SIGMA = 5.0
"""A peak a hypothesis accounts for counts fully in the ranking once its share is 5σ."""
INV_ACCOUNTED_FULL_SIGMA = 1.0 / ACCOUNTED_FULL_SIGMA
RANK_WEIGHT_PER_PEAK = 0.25
"""rank = confidence × (1 + 0.25 × peaks accounted for): hypotheses that explain more peaks
claim first (Ba-133's eight peaks before Xe-133's 81 keV alone)."""
CANDIDATE_SHARE = 0.5
"""Hypotheses below half the reporting threshold are not ranked (claims only take area away,
and a NORM chain below it that shares no peak cannot gain from the joint fit)."""
HOLDS_AREA_SIGMA = 2.0
"""A peak still holds area (can be used) while its residual area is ≥ 2σ of its area."""
RESCORE_SIGMA = 0.1
"""A nuclide is rescored when a peak it uses lost more than 0.1σ of area since it was scored
(the background chains predict a few counts on many peaks, which changes no score)."""
NORM_ONLY_FACTOR = 0.5
"""A source seen only on peaks the background explains just as well (a strong NORM line
matches them, or a NORM line sits nearer their centroids than the source's lines, beyond
the centroid uncertainty: ``norm.norm_explained``) is half as credible: background alone
must not make a threat."""
STRONG_SIGMA = 10.0
"""A peak strong enough to be the parent of a label and to reorder claims."""
WITHIN_CHAIN_RATIO = 0.65
"""A nuclide inside an ambient chain (Th-228 in Th-232) is not reported while the chain's
first-scoring confidence is at least this share of its own: the chain explains its peaks.
On 120 synthetic backgrounds (CZT, CsI, NaI, CLYC) Th-232 scored ≥ 0.69 of Th-228; with a
Th-228 source on the GR1, 0.51–0.61."""
TIE_CONFIDENCE = 0.1
"""Hypotheses on exactly the same peaks whose first-scoring confidences differ by less than
this share of the reported one are a tie (a missed line of one of them, Na-22's
1274.5 keV, breaks it)."""

# --- the joint NORM fit --------------------------------------------------------------------

NORM_OVERPREDICTION = 2.0
"""A NORM fit predicting over twice what a peak holds (and ``NORM_OVERPREDICTION_SIGMA``
more) was pulled up by a source on another peak; within ×2 is the blending of close lines
(Pb-214 295/352 keV split unevenly at CsI resolution) and the generic efficiency."""
NORM_OVERPREDICTION_SIGMA = 3.0
NORM_MIN_PEAKS = 2
"""A chain that should show several strong lines must account for at least two peaks."""

# --- numeric guards ------------------------------------------------------------------------

TINY = 1e-300
"""Floor of a denominator that is a sum of squares or a response (0 only when empty)."""
MIN_RATIO = 1e-12
"""Floor of an area ratio before its inverse is taken."""
MIN_AREA_UNC = 1e-9
"""Floor of a peak's area uncertainty (counts) before its inverse square is taken."""
