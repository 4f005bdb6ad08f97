"""Pulse-shape discrimination for CLYC: PSD ratio, n/γ boundary, FOM, gain. No I/O.

PSD ratio R = (energy − short_sum) / energy, the tail fraction. ⁶Li(n,α)t
pulses lack CLYC's fast core-valence light and carry a 1 µs Ce-STE tail, so
thermal neutrons sit at larger R than gammas of the same electron-equivalent
energy, in a compact peak near 3.2 MeVee.

Everything works on an accumulated 2-D histogram (`PsdHistogram`: energy rows of
4 MCA bins × 1024 R bins), so the estimate can be redone at any time as data
accumulate, at a cost independent of the number of events:

1. Gamma reference: the median R of the lowest-energy 30 % of events (gammas there
   outnumber everything).
2. Neutron peak: per band of 64 MCA bins, the gamma R width from the left half of
   the band's R distribution (R below the gamma mode holds no neutrons); events
   above mode + 5σ are neutron-like; the peak of their energy histogram, refined
   by iterated ±3σ moments, is the thermal-neutron peak.
3. Gain: given (device info / --kev-per-bin) or self-calibrated as 3200 keVee over
   the peak's MCA bin, unless the peak runs into full scale (gain too high: the
   digitiser saturates, `saturated` is set and no gain is claimed).
4. Window: peak × (1 ± 15 %); a two-Gaussian EM fit of R in the window gives
   μ, σ, weights; the boundary is where the weighted densities cross;
   FOM = |μn − μγ| / (FWHMn + FWHMγ) with a delta-method uncertainty from the
   MLE variances σ²/N (mean) and σ²/2N (width).

Neutrons are events inside the window with R above the boundary; all other
valid events are gammas (their spectrum goes to shared.spectra).
References: Zaitseva/Glodo-style PSD FOM (FOM = separation / ΣFWHM, as in seed
ref. [19]); D'Olympia et al., NIM A 714 (2013) 121 for CLYC pulse shapes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.devices.emorpho.listmode import MCA_BINS

NEUTRON_PEAK_KEVEE = 3200.0
"""Thermal-neutron peak of CLYC in electron-equivalent keV (Barzilov et al. §2.2)."""
E_SHIFT = 6
E_ROWS = 65536 >> E_SHIFT
BINS_PER_ROW = MCA_BINS // E_ROWS
R_BITS = 10
R_BINS = 1 << R_BITS
R_WIDTH = 1.0 / R_BINS
R_CENTERS = (np.arange(R_BINS) + 0.5) * R_WIDTH
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
DEFAULT_WINDOW_FRAC = 0.15
_LOW_ROWS_SKIPPED = 4
"""Rows below MCA bin 16: R is too coarsely quantised there to use."""
_BAND_ROWS = 16
_GAMMA_QUANTILE = 0.30
_NEUTRON_SIGMAS = 5.0
_MIN_EVENTS = 20
_DENSE_ADD_EVENTS = E_ROWS * R_BINS // 4
"""From this many events on, one dense bincount over all cells is cheaper than scatter-adds."""


def psd_ratio(energy: np.ndarray, short_sum: np.ndarray) -> np.ndarray:
    """R = (energy − short_sum)/energy as float32 (energy must be > 0)."""
    e = energy.astype(np.float32)
    return (e - short_sum.astype(np.float32)) / e


class PsdHistogram:
    """Accumulated counts over (energy row, R bin); `add` is vectorised."""

    def __init__(self) -> None:
        self.counts = np.zeros((E_ROWS, R_BINS), dtype=np.int64)

    def add(self, energy: np.ndarray, short_sum: np.ndarray) -> None:
        """Accumulate valid events (0 < energy, short_sum ≤ energy)."""
        if energy.size == 0:
            return
        e = energy.astype(np.int32)
        tail = e - short_sum.astype(np.int32)
        r_idx = np.minimum((tail << R_BITS) // e, R_BINS - 1)
        flat = (e >> E_SHIFT) * R_BINS + r_idx
        if flat.size < _DENSE_ADD_EVENTS:
            # A live window's few thousand events: scatter-add beats a 1 M-cell bincount 100×.
            np.add.at(self.counts.reshape(-1), flat, 1)
        else:
            self.counts += np.bincount(flat, minlength=E_ROWS * R_BINS).reshape(E_ROWS, R_BINS)

    @property
    def total(self) -> int:
        return int(self.counts.sum())


@dataclass(frozen=True, slots=True)
class NeutronPeak:
    """Thermal-neutron peak in raw MCA bins, from the neutron-like events."""

    center_bin: float
    sigma_bin: float
    n_events: int
    threshold_r: float
    """R above which events at the peak counted as neutron-like (fallback boundary)."""


@dataclass(frozen=True, slots=True)
class TwoGaussian:
    """EM fit of the R distribution in the window: gamma (low R) and neutron (high R)."""

    w_gamma: float
    mu_gamma: float
    sigma_gamma: float
    n_gamma: float
    w_neutron: float
    mu_neutron: float
    sigma_neutron: float
    n_neutron: float
    iterations: int


@dataclass(frozen=True, slots=True)
class PsdEstimate:
    """Current n/γ model; `boundary` is None only when no neutron peak was found."""

    status: str
    """'ok', or why FOM is missing ('no neutron peak', 'too few gammas in window', ...)."""
    gain_keV_per_bin: float | None = None
    gain_source: str = "none"
    neutron_peak_bin: float | None = None
    neutron_sigma_bin: float | None = None
    window_energy: tuple[int, int] | None = None
    """Neutron/FOM window as [lo, hi) in raw energy words (16 × MCA bin)."""
    boundary: float | None = None
    fit: TwoGaussian | None = None
    fom: float | None = None
    fom_unc: float | None = None
    saturated: bool = False
    """The neutron peak touches full scale: its position (and a self-calibration) is unknown."""

    @property
    def neutron_peak_keVee(self) -> float | None:
        if self.neutron_peak_bin is None or self.gain_keV_per_bin is None:
            return None
        return self.neutron_peak_bin * self.gain_keV_per_bin

    @property
    def neutron_fwhm_keVee(self) -> float | None:
        if self.neutron_sigma_bin is None or self.gain_keV_per_bin is None:
            return None
        return FWHM_PER_SIGMA * self.neutron_sigma_bin * self.gain_keV_per_bin

    @property
    def window_keVee(self) -> tuple[float, float] | None:
        if self.window_energy is None or self.gain_keV_per_bin is None:
            return None
        lo, hi = self.window_energy
        g = self.gain_keV_per_bin / 16.0
        return (lo * g, hi * g)


def _smooth(x: np.ndarray, width: int) -> np.ndarray:
    return np.convolve(x, np.ones(width) / width, mode="same")


def otsu_split(counts: np.ndarray) -> int:
    """Index t maximising the between-class variance of bins [0, t) and [t, n)."""
    c = counts.astype(float)
    x = np.arange(c.size, dtype=float)
    w0 = np.cumsum(c)[:-1]
    total = c.sum()
    w1 = total - w0
    m0 = np.cumsum(c * x)[:-1]
    mu_t = (c * x).sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (mu_t * w0 / total - m0) ** 2 / (w0 * w1 / total)
    between[~np.isfinite(between)] = -1.0
    return int(np.argmax(between)) + 1


def gamma_reference_bin(hist: np.ndarray) -> int | None:
    """R bin of the gamma band: the median R of the lowest-energy 30 % of events.

    The median, not the mode: at low energy the gamma band is broad and piles up
    at R = 0, which would drag a smoothed mode to the edge.
    """
    rows = hist[_LOW_ROWS_SKIPPED:]
    per_row = rows.sum(axis=1)
    total = per_row.sum()
    if total < _MIN_EVENTS:
        return None
    last = int(np.searchsorted(np.cumsum(per_row), _GAMMA_QUANTILE * total)) + 1
    cum = np.cumsum(rows[:last].sum(axis=0))
    return int(np.searchsorted(cum, 0.5 * cum[-1]))


def locate_neutron_peak(hist: np.ndarray) -> NeutronPeak | None:
    """Find the thermal-neutron peak as the energy peak of neutron-like events."""
    mu_bin = gamma_reference_bin(hist)
    if mu_bin is None or mu_bin < 2:
        return None
    mu = R_CENTERS[mu_bin]
    bands = hist.reshape(E_ROWS // _BAND_ROWS, _BAND_ROWS, R_BINS).sum(axis=1)
    left = bands[:, :mu_bin].astype(float)
    n_left = left.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = (left * (R_CENTERS[:mu_bin] - mu) ** 2).sum(axis=1) / n_left
    sigma = np.sqrt(var)
    ok = n_left >= _MIN_EVENTS
    if not ok.any():
        return None
    idx = np.where(ok, np.arange(ok.size), -1)
    below = np.maximum.accumulate(idx)  # nearest usable band at or below
    first = int(np.argmax(ok))
    sigma = sigma[np.where(below >= 0, below, first)]
    thr_band = np.ceil((mu + _NEUTRON_SIGMAS * sigma) / R_WIDTH).astype(int)
    # Neutron-like events per row: the row's counts at R bins ≥ its band's threshold. One
    # slice sum per band reads each cell at most once (a reversed cumulative sum over the whole
    # histogram, the obvious vector form, was 3/4 of the estimate's time).
    like = np.empty(E_ROWS)
    for band, thr in enumerate(np.minimum(thr_band, R_BINS).tolist()):
        rows_of_band = slice(band * _BAND_ROWS, (band + 1) * _BAND_ROWS)
        like[rows_of_band] = hist[rows_of_band, thr:].sum(axis=1)
    like[:_LOW_ROWS_SKIPPED] = 0.0
    if like.sum() < _MIN_EVENTS:
        return None
    p = int(np.argmax(_smooth(like, 5)))
    rows = np.arange(E_ROWS, dtype=float)
    center, half = p + 0.5, max(3.0, 0.1 * p)
    std = 0.0
    for _ in range(8):
        sel = np.abs(rows + 0.5 - center) <= half
        n = like[sel].sum()
        if n <= 0:
            return None
        c_new = float((like[sel] * (rows[sel] + 0.5)).sum() / n)
        var_rows = float((like[sel] * (rows[sel] + 0.5 - c_new) ** 2).sum() / n) - 1.0 / 12.0
        std = math.sqrt(max(var_rows, 1.0 / 12.0))
        converged = abs(c_new - center) < 1e-3
        center, half = c_new, max(3.0 * std, 2.0)
        if converged:
            break
    sel = np.abs(rows + 0.5 - center) <= half
    peak_band = min(int(center) // _BAND_ROWS, thr_band.size - 1)
    return NeutronPeak(
        center_bin=center * BINS_PER_ROW,
        sigma_bin=std * BINS_PER_ROW,
        n_events=int(like[sel].sum()),
        threshold_r=float(min(thr_band[peak_band], R_BINS) * R_WIDTH),
    )


def _moments(c: np.ndarray, x: np.ndarray) -> tuple[float, float, float]:
    n = float(c.sum())
    mu = float((c * x).sum() / n)
    var = float((c * (x - mu) ** 2).sum() / n)
    return n, mu, math.sqrt(max(var, R_WIDTH**2 / 12.0))


def fit_two_gaussians(counts: np.ndarray, split: int, max_iter: int = 500) -> TwoGaussian | None:
    """EM for a two-Gaussian mixture on binned R, started from a split at bin `split`.

    Returns None when either side of the split holds fewer than 20 events.
    Sheppard's correction (h²/12) removes the binning's share of the variance.
    """
    c = counts.astype(float)
    x = R_CENTERS
    if c[:split].sum() < _MIN_EVENTS or c[split:].sum() < _MIN_EVENTS:
        return None
    n_g, mu_g, s_g = _moments(c[:split], x[:split])
    n_n, mu_n, s_n = _moments(c[split:], x[split:])
    total = c.sum()
    w_g, w_n = n_g / total, n_n / total
    floor = R_WIDTH / 2.0
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - `it` is reported
        lg = np.log(w_g) - np.log(s_g) - 0.5 * ((x - mu_g) / s_g) ** 2
        ln = np.log(w_n) - np.log(s_n) - 0.5 * ((x - mu_n) / s_n) ** 2
        top = np.maximum(lg, ln)
        pg, pn = np.exp(lg - top), np.exp(ln - top)
        resp_n = pn / (pg + pn)
        cn = c * resp_n
        cg = c - cn
        n_n, n_g = float(cn.sum()), float(cg.sum())
        if n_n < 1.0 or n_g < 1.0:
            return None
        new_mu_g = float((cg * x).sum() / n_g)
        new_mu_n = float((cn * x).sum() / n_n)
        s_g = math.sqrt(max((cg * (x - new_mu_g) ** 2).sum() / n_g - R_WIDTH**2 / 12, floor**2))
        s_n = math.sqrt(max((cn * (x - new_mu_n) ** 2).sum() / n_n - R_WIDTH**2 / 12, floor**2))
        shift = abs(new_mu_g - mu_g) + abs(new_mu_n - mu_n)
        mu_g, mu_n = new_mu_g, new_mu_n
        w_g, w_n = n_g / total, n_n / total
        if shift < 1e-9:
            break
    return TwoGaussian(w_g, mu_g, s_g, n_g, w_n, mu_n, s_n, n_n, it)


def crossing_boundary(fit: TwoGaussian) -> float:
    """R between the means where the weighted Gaussian densities are equal."""
    lo, hi = sorted((fit.mu_gamma, fit.mu_neutron))
    x = np.linspace(lo, hi, 4001)
    d = (
        math.log(fit.w_gamma / fit.sigma_gamma)
        - 0.5 * ((x - fit.mu_gamma) / fit.sigma_gamma) ** 2
        - math.log(fit.w_neutron / fit.sigma_neutron)
        + 0.5 * ((x - fit.mu_neutron) / fit.sigma_neutron) ** 2
    )
    sign = np.nonzero(np.diff(np.sign(d)))[0]
    if sign.size == 0:
        return 0.5 * (lo + hi)
    i = int(sign[0])
    return float(x[i] - d[i] * (x[i + 1] - x[i]) / (d[i + 1] - d[i]))


def figure_of_merit(fit: TwoGaussian) -> tuple[float, float]:
    """FOM = |μn − μγ|/(FWHMn + FWHMγ) and its 1σ uncertainty (delta method)."""
    sep = abs(fit.mu_neutron - fit.mu_gamma)
    width = FWHM_PER_SIGMA * (fit.sigma_gamma + fit.sigma_neutron)
    fom = sep / width
    var_sep = fit.sigma_gamma**2 / fit.n_gamma + fit.sigma_neutron**2 / fit.n_neutron
    var_width = FWHM_PER_SIGMA**2 * (
        fit.sigma_gamma**2 / (2 * fit.n_gamma) + fit.sigma_neutron**2 / (2 * fit.n_neutron)
    )
    unc = math.sqrt(var_sep / width**2 + (sep / width**2) ** 2 * var_width)
    return fom, unc


def estimate(
    hist: PsdHistogram | np.ndarray,
    kev_per_bin: float | None = None,
    window_frac: float = DEFAULT_WINDOW_FRAC,
) -> PsdEstimate:
    """Estimate gain, window, boundary and FOM from the accumulated histogram."""
    counts = hist.counts if isinstance(hist, PsdHistogram) else hist
    if kev_per_bin is not None and not (math.isfinite(kev_per_bin) and kev_per_bin > 0):
        raise ValueError(f"kev_per_bin must be a positive number, got {kev_per_bin}")
    if not 0.0 < window_frac < 1.0:
        raise ValueError(f"window_frac must be in (0, 1), got {window_frac}")
    given = kev_per_bin is not None
    peak = locate_neutron_peak(counts)
    if peak is None:
        return PsdEstimate(
            status="no neutron peak",
            gain_keV_per_bin=kev_per_bin,
            gain_source="given" if given else "none",
        )
    saturated = peak.center_bin + 3.0 * peak.sigma_bin >= MCA_BINS - BINS_PER_ROW
    if given:
        gain: float | None = kev_per_bin
    else:
        gain = None if saturated else NEUTRON_PEAK_KEVEE / peak.center_bin
    lo_row = max(math.floor(peak.center_bin * (1 - window_frac) / BINS_PER_ROW), 0)
    hi_row = min(math.ceil(peak.center_bin * (1 + window_frac) / BINS_PER_ROW), E_ROWS)
    window = (lo_row << E_SHIFT, hi_row << E_SHIFT)
    r_hist = counts[lo_row:hi_row].sum(axis=0)
    base = dict(
        gain_keV_per_bin=gain,
        gain_source="given" if given else ("none" if saturated else "self-calibrated"),
        saturated=saturated,
        neutron_peak_bin=peak.center_bin,
        neutron_sigma_bin=peak.sigma_bin,
        window_energy=window,
    )
    split = otsu_split(r_hist)
    fit = fit_two_gaussians(r_hist, split)
    if fit is None or fit.mu_neutron <= fit.mu_gamma:
        few = "gammas" if r_hist[:split].sum() < _MIN_EVENTS else "neutrons"
        return PsdEstimate(status=f"too few {few} in window", boundary=peak.threshold_r, **base)
    fom, unc = figure_of_merit(fit)
    return PsdEstimate(
        status="ok", boundary=crossing_boundary(fit), fit=fit, fom=fom, fom_unc=unc, **base
    )


def classify_neutrons(
    energy: np.ndarray, short_sum: np.ndarray, est: PsdEstimate, r: np.ndarray | None = None
) -> np.ndarray:
    """Boolean mask: inside the neutron window and R above the boundary.

    Pass `r` (from `psd_ratio`) when it is already computed.
    """
    if est.boundary is None or est.window_energy is None:
        return np.zeros(energy.shape, dtype=bool)
    if r is None:
        r = psd_ratio(energy, short_sum)
    lo, hi = est.window_energy
    return (r > np.float32(est.boundary)) & (energy >= lo) & (energy < hi)


def neutrons_in_histogram(hist: PsdHistogram | np.ndarray, est: PsdEstimate) -> int:
    """Neutron count implied by the histogram and an estimate (bins above the boundary)."""
    counts = hist.counts if isinstance(hist, PsdHistogram) else hist
    if est.boundary is None or est.window_energy is None:
        return 0
    lo, hi = (w >> E_SHIFT for w in est.window_energy)
    first = math.floor(est.boundary / R_WIDTH + 0.5)
    return int(counts[lo:hi, first:].sum())


class PsdTracker:
    """Incremental PSD for a live stream: accumulate, re-estimate as data grow, classify.

    Re-estimation runs when the new events since the last estimate reach
    max(min_new, growth × total): early on the model updates quickly, later
    its cost stays logarithmic in the event count. Before any neutron peak
    is found every event counts as a gamma (none is classified neutron).
    """

    def __init__(
        self,
        kev_per_bin: float | None = None,
        window_frac: float = DEFAULT_WINDOW_FRAC,
        min_new: int = 2000,
        growth: float = 0.1,
    ) -> None:
        self.kev_per_bin = kev_per_bin
        self.window_frac = window_frac
        self.min_new = min_new
        self.growth = growth
        self.hist = PsdHistogram()
        self.estimate = PsdEstimate(status="no data", gain_keV_per_bin=kev_per_bin)
        self._total = 0
        self._at_last_estimate = 0

    def update(self, energy: np.ndarray, short_sum: np.ndarray) -> np.ndarray:
        """Add valid events; returns their neutron mask under the current model."""
        self.hist.add(energy, short_sum)
        self._total += int(energy.size)
        new = self._total - self._at_last_estimate
        if new >= max(self.min_new, self.growth * self._at_last_estimate):
            self.estimate = estimate(self.hist, self.kev_per_bin, self.window_frac)
            self._at_last_estimate = self._total
        return classify_neutrons(energy, short_sum, self.estimate)
