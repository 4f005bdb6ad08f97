"""Net photopeak counts of ROIs: the ROI's counts minus the continuum under the peak. Pure.

Why: the gross counts of an ROI window hold the photopeak *and* whatever continuum lies under
it — the Compton continuum of every harder line in the field (Co-60's covers 662 keV) and the
background. Only the photopeak part says "this nuclide, this much". Standard side-window
subtraction (Knoll, *Radiation Detection and Measurement*, ch. 18; Gilmore, *Practical Gamma-ray
Spectrometry*, ch. 5): a window of half the ROI's width on each side, the continuum taken as
linear between the two windows' mean densities, integrated over the ROI:

    B = W · [(1 − a) · N_L / W_L + a · N_R / W_R],   a = (c − c_L) / (c_R − c_L)
    net = N − B,   var(net) = N + (W(1 − a)/W_L)² · N_L + (W·a/W_R)² · N_R

(W, c: the ROI's width and centre in keV; N_L, W_L, c_L and N_R, W_R, c_R the side windows').
All counts are Poisson, so the variance is the counts propagated. A side window outside the
spectrum is left out (the continuum is then flat at the other side's density); with neither,
the continuum is 0 and net = N.

Known bias: the CZT photopeak's low-energy tail (hole trapping) puts a few per cent of the peak
into the left window, so the net is that much low — the same fraction at every position, so
maps and localisation are not biased, only the absolute photopeak efficiency.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

SIDE_WIDTH_FRACTION = 0.5
"""Each side window is this fraction of the ROI's width."""


class Window(Protocol):
    lo_keV: float
    hi_keV: float


@dataclass(frozen=True)
class NetWindows:
    """Channel masks of each ROI and its side windows, and the continuum coefficients."""

    roi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    coef_left: np.ndarray
    coef_right: np.ndarray

    def net(self, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gross ROI counts, net counts, variance of net) of one window's channel counts."""
        gross = self.roi @ counts
        n_left = self.left @ counts
        n_right = self.right @ counts
        net = gross - self.coef_left * n_left - self.coef_right * n_right
        var = gross + self.coef_left**2 * n_left + self.coef_right**2 * n_right
        return gross, net, var


def _span(
    centre: np.ndarray, width: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, float, float]:
    """Mask of the channels whose centre is in [lo, hi); their total width and mean energy."""
    mask = (centre >= lo) & (centre < hi)
    total = float(width[mask].sum())
    mean = float((centre[mask] * width[mask]).sum() / total) if total > 0 else 0.5 * (lo + hi)
    return mask, total, mean


def net_windows(rois: Sequence[Window], energy_cal_keV: Sequence[float], n: int) -> NetWindows:
    """The masks and coefficients of `rois` for a calibration E(ch) = Σ c_k ch^k of n channels
    (a channel belongs to a window when its centre E(ch) does)."""
    centre = np.polynomial.polynomial.polyval(np.arange(n), energy_cal_keV)
    edges = np.polynomial.polynomial.polyval(np.arange(n + 1) - 0.5, energy_cal_keV)
    width = np.abs(np.diff(edges))
    masks = np.zeros((3, len(rois), n), dtype=np.int64)
    coefs = np.zeros((2, len(rois)))
    for k, roi in enumerate(rois):
        side = SIDE_WIDTH_FRACTION * (roi.hi_keV - roi.lo_keV)
        m, w, c = _span(centre, width, roi.lo_keV, roi.hi_keV)
        ml, wl, cl = _span(centre, width, max(0.0, roi.lo_keV - side), roi.lo_keV)
        mr, wr, cr = _span(centre, width, roi.hi_keV, roi.hi_keV + side)
        masks[0, k], masks[1, k], masks[2, k] = m, ml, mr
        if wl > 0 and wr > 0:
            a = (c - cl) / (cr - cl)
            coefs[0, k], coefs[1, k] = w * (1.0 - a) / wl, w * a / wr
        elif wl > 0:
            coefs[0, k] = w / wl
        elif wr > 0:
            coefs[1, k] = w / wr
    return NetWindows(masks[0], masks[1], masks[2], coefs[0], coefs[1])
