"""Energy calibration of a spectrum that came without one, from its own peaks.

Files such as the IAEA SPE from a Kromek D3S carry no calibration. Field instruments
calibrate on lines that are nearly always there (K-40, the U and Th chains) or on the usual
check sources. We search the channel spectrum with a ladder of widths (the resolution is unknown as
well), then scan a fine logarithmic grid of gains
(E = g·x, 0.02–20 keV/channel) and score each gain by how many significant peaks land on
those common lines and how many strong ones land nowhere; the best gain is refined by least
squares through the matched pairs (quadratic through the origin when three or more lines
match, to absorb a scintillator's non-proportionality). It is a starting point: the result
says so (``calibration_source``), and identification then allows a 2 % energy error.
"""

from __future__ import annotations

import numpy as np

from shared.spectra.model import EnergyCalibration, ResolutionModel
from shared.spectra.search import search_channels

__all__ = ["COMMON_LINES_KEV", "auto_calibrate"]

# (energy keV, weight): background lines and the most common check sources.
COMMON_LINES_KEV = np.array(
    [
        (59.5, 0.5),
        (81.0, 0.5),
        (122.1, 0.5),
        (238.6, 0.6),
        (295.2, 0.4),
        (351.9, 0.6),
        (356.0, 0.8),
        (511.0, 0.5),
        (583.2, 0.5),
        (609.3, 0.8),
        (661.7, 1.0),
        (911.2, 0.5),
        (969.0, 0.3),
        (1120.3, 0.4),
        (1173.2, 0.7),
        (1332.5, 0.7),
        (1460.8, 1.0),
        (1764.5, 0.5),
        (2614.5, 0.8),
    ]
)


def auto_calibrate(
    counts: np.ndarray,
    resolution: ResolutionModel | None = None,
    *,
    gain_range: tuple[float, float] = (0.02, 20.0),
    step: float = 0.01,
) -> EnergyCalibration:
    """Best calibration E(x) for ``counts``; ValueError when no gain explains any peak."""
    counts = np.asarray(counts, dtype=float)
    n = counts.size
    x = np.arange(n) + 0.5
    # Search once per width of a ladder FWHM_ch = s·√x (the √E shape of any scintillator or
    # semiconductor seen in channels, for any gain) and keep each peak at its best width.
    xs_all, sig_all, w_all = [], [], []
    for s in np.geomspace(0.05, 4.0, 12):
        fwhm_ch = np.maximum(s * np.sqrt(x), 1.5)
        c = search_channels(counts, fwhm_ch, threshold=4.0)
        xs_all.append(c.centroid_ch + 0.5)
        sig_all.append(c.significance)
        w_all.append(c.fwhm_ch)
    xp_all = np.concatenate(xs_all)
    sig_all = np.concatenate(sig_all)
    w_all = np.concatenate(w_all)
    keep: list[int] = []
    for i in np.argsort(-sig_all):
        if all(abs(xp_all[i] - xp_all[j]) > 0.5 * w_all[j] for j in keep):
            keep.append(int(i))
    xp, sig, w_ch = xp_all[keep], np.minimum(sig_all[keep], 30.0), w_all[keep]
    if xp.size == 0:
        raise ValueError("no energy calibration: the spectrum has no clear peak")
    del resolution  # the widths found stand in for the resolution, which is unknown too
    fine = np.exp(np.arange(np.log(gain_range[0]), np.log(gain_range[1]), step))
    ref_e, ref_w = COMMON_LINES_KEV[:, 0], COMMON_LINES_KEV[:, 1]
    best_score, best = 0.0, None
    for g in fine:
        e = g * xp
        j = np.clip(np.searchsorted(ref_e, e), 1, ref_e.size - 1)
        j = np.where(np.abs(e - ref_e[j - 1]) < np.abs(e - ref_e[j]), j - 1, j)
        hit = np.abs(e - ref_e[j]) <= 0.6 * g * w_ch
        in_range = (e > 40.0) & (e < 3000.0)
        score = float((ref_w[j] * sig)[hit].sum() - 0.3 * sig[in_range & ~hit].sum())
        if score > best_score:
            best_score, best = score, (xp[hit], ref_e[j][hit])
    if best is None or best[0].size == 0:
        raise ValueError("no energy calibration: no peak matches a common line at any gain")
    xs, es = best
    if np.unique(es).size >= 3:
        a = np.stack([xs, xs * xs], axis=1)
        (c1, c2), *_ = np.linalg.lstsq(a, es, rcond=None)
        cal = EnergyCalibration((0.0, float(c1), float(c2)))
        if c1 > 0 and cal.is_monotonic(n):
            return cal
    return EnergyCalibration.linear(float((xs * es).sum() / (xs * xs).sum()))
