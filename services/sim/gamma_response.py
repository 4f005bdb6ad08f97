"""Expected pulse-height spectrum of a gamma detector, and a sampler of events from it.

Why a parametric model and not Monte Carlo: the emulators need a spectrum for whatever rates
the field gives, every few milliseconds, for many drones; a response built from a handful of
closed forms takes milliseconds, is deterministic, and has every feature the spectrum analysis
must cope with (photopeaks with a CZT low-energy tail, Compton continua and edges, backscatter,
CdTe escape peaks, NORM background). The CLYC emulator uses the same model with no tail and no
escape lines.

Components for a line of energy E and incident rate R (photons/s reaching the detector):

* detected D = R·ε(E), ε the interaction probability (log-log table), split by the peak-to-total
  ratio P(E) into the full-energy peak D·P and the Compton continuum D·(1 − P);
* photopeak: Gaussian of FWHM(E) = √(a + bE + cE²) plus, for CZT, a fraction t(E) in a
  low-energy exponential tail convolved with the same Gaussian (hole trapping; an exponentially
  modified Gaussian, cf. the Hypermet skew term, Phillips & Marlow 1976);
* escape peaks: a fraction f_k(E) of the photopeak moved to E − E_x for each X-ray k (Cd Kα
  23.2 keV, Te Kα 27.5 keV) when E is above the K edge, falling exponentially with E;
* Compton continuum: the Klein–Nishina electron-energy spectrum dσ/dT on [0, T_max],
  T_max = E·2α/(1 + 2α), α = E/m_e c², smeared by the resolution (single scatters only: the
  multiple-Compton fill between edge and peak is not modelled);
* backscatter: photons scattered through 110–180° in the surroundings, E' = E/(1 + α(1 − cosθ)),
  Klein–Nishina weighted, a fraction of D, smeared (the ~180–250 keV hump);
* background: a NORM-like continuum ∝ exp(−E/E₀) above `min_keV`, plus the K-40 1460.8 keV
  line through the same response.

Rates out are expected counts per channel per second (before the device's LLD and dead time).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr
from scipy.stats import exponnorm

ELECTRON_MASS_KEV = 510.99895
K40_KEV = 1460.82
_SMEAR_SIGMAS = 5.0


@dataclass(frozen=True)
class GammaLine:
    """A gamma line: energy and photons per second incident on the detector."""

    energy_keV: float
    rate_cps: float

    def __post_init__(self) -> None:
        if not 0.0 < self.energy_keV < 100_000.0:
            raise ValueError(f"gamma line energy {self.energy_keV} keV is not physical")
        if not 0.0 <= self.rate_cps < 1e12:
            raise ValueError(f"gamma line rate {self.rate_cps} cps must be >= 0 and finite")


@dataclass(frozen=True)
class EscapeLine:
    """An X-ray that can escape after photoabsorption (a peak at E − xray_keV)."""

    xray_keV: float
    edge_keV: float
    fraction_at_edge: float
    e_fold_keV: float

    def fraction(self, energy_keV: np.ndarray) -> np.ndarray:
        e = np.asarray(energy_keV, dtype=float)
        f = self.fraction_at_edge * np.exp(-(e - self.edge_keV) / self.e_fold_keV)
        return np.where(e > self.edge_keV, f, 0.0)


@dataclass(frozen=True)
class Background:
    """Environmental background: a NORM-like exponential continuum and the K-40 line."""

    continuum_cps: float = 2.0
    e_fold_keV: float = 250.0
    min_keV: float = 20.0
    k40_incident_cps: float = 1.0
    """K-40 1460.8 keV photons/s on the detector (goes through the full response)."""


@dataclass(frozen=True)
class DetectorResponse:
    """What the spectrum model needs to know about a detector and its MCA."""

    n_channels: int
    energy_cal_keV: tuple[float, ...]
    """E(ch) = Σ c_k ch^k keV, ch the channel index (channel centre)."""
    fwhm_model_keV: tuple[float, float, float]
    """FWHM(E) = √(a + bE + cE²) keV as (a, b, c), as in `SensorInfo.fwhm_model_keV`."""
    efficiency_keV: tuple[float, ...]
    efficiency: tuple[float, ...]
    """Interaction probability per incident photon at `efficiency_keV` (log-log interpolated)."""
    peak_to_total_keV: tuple[float, ...]
    peak_to_total: tuple[float, ...]
    tail_fraction_662: float = 0.0
    """Fraction of the photopeak in the low-energy tail at 662 keV; scales as √(E/662)."""
    tail_slope_fwhm: float = 1.0
    """Mean of the tail's exponential, in units of FWHM(E)."""
    escape_lines: tuple[EscapeLine, ...] = ()
    backscatter_fraction: float = 0.0

    def __post_init__(self) -> None:
        if self.n_channels < 2:
            raise ValueError("a detector needs at least 2 channels")
        if len(self.efficiency_keV) != len(self.efficiency) or len(self.efficiency) < 2:
            raise ValueError("efficiency table needs >= 2 matching energies and values")
        if len(self.peak_to_total_keV) != len(self.peak_to_total) or len(self.peak_to_total) < 2:
            raise ValueError("peak-to-total table needs >= 2 matching energies and values")
        edges = self.channel_edges_keV()
        if np.any(np.diff(edges) <= 0):
            raise ValueError("energy calibration must increase over all channels")

    def energy_keV(self, channel: np.ndarray | float) -> np.ndarray:
        """Energy at (fractional) channel positions."""
        ch = np.asarray(channel, dtype=float)
        return np.polynomial.polynomial.polyval(ch, self.energy_cal_keV)

    def channel_edges_keV(self) -> np.ndarray:
        """n_channels + 1 bin edges: channel i spans [E(i − ½), E(i + ½))."""
        return self.energy_keV(np.arange(self.n_channels + 1) - 0.5)

    def fwhm_keV(self, energy_keV: np.ndarray | float) -> np.ndarray:
        a, b, c = self.fwhm_model_keV
        e = np.asarray(energy_keV, dtype=float)
        return np.sqrt(np.maximum(a + b * e + c * e * e, 1e-6))

    def sigma_keV(self, energy_keV: np.ndarray | float) -> np.ndarray:
        return self.fwhm_keV(energy_keV) / (2.0 * np.sqrt(2.0 * np.log(2.0)))

    def efficiency_at(self, energy_keV: float) -> float:
        return _loglog(energy_keV, self.efficiency_keV, self.efficiency)

    def peak_to_total_at(self, energy_keV: float) -> float:
        return min(1.0, _loglog(energy_keV, self.peak_to_total_keV, self.peak_to_total))

    def tail_fraction(self, energy_keV: float) -> float:
        return float(np.clip(self.tail_fraction_662 * np.sqrt(energy_keV / 662.0), 0.0, 0.6))


def _loglog(x: float, xs: Sequence[float], ys: Sequence[float]) -> float:
    lx = np.log(np.clip(x, xs[0], xs[-1]))
    return float(np.exp(np.interp(lx, np.log(xs), np.log(ys))))


# CdTe/CZT total mass attenuation (cm²/g, coherent included), approximate NIST XCOM values.
_CZT_MU_KEV = (20, 50, 100, 150, 200, 300, 400, 500, 662, 800, 1000, 1500, 2000, 3000)
_CZT_MU_CM2_G = (
    19.0,
    12.0,
    2.1,
    0.75,
    0.42,
    0.20,
    0.135,
    0.105,
    0.080,
    0.070,
    0.059,
    0.047,
    0.042,
    0.037,
)
CZT_DENSITY_G_CM3 = 5.78


def gr1_czt(
    keV_per_channel: float = 0.75,
    thickness_cm: float = 1.0,
    fwhm_model_keV: tuple[float, float, float] = (16.0, 0.06, 2.0e-4),
) -> DetectorResponse:
    """Kromek GR1: 1 cm³ CZT, 4096 channels, ~1.8 % FWHM at 662 keV (spec: < 2 %).

    Efficiency 1 − exp(−μρL) for a 1 cm² face; peak-to-total (E/100 keV)^−0.85 (≈ 0.2 at
    662 keV, typical of a 1 cm³ CZT); tail 20 % at 662 keV. The calibration is nominal
    (0.75 keV/channel, 3 MeV full scale), to be replaced by a measured one.
    """
    mu_l = np.asarray(_CZT_MU_CM2_G) * CZT_DENSITY_G_CM3 * thickness_cm
    eff = 1.0 - np.exp(-mu_l)
    p2t_keV = (20.0, 100.0, 200.0, 500.0, 1000.0, 3000.0)
    p2t = tuple(float(min(1.0, (e / 100.0) ** -0.85)) for e in p2t_keV)
    return DetectorResponse(
        n_channels=4096,
        energy_cal_keV=(0.0, keV_per_channel),
        fwhm_model_keV=fwhm_model_keV,
        efficiency_keV=tuple(float(e) for e in _CZT_MU_KEV),
        efficiency=tuple(float(max(v, 1e-9)) for v in eff),
        peak_to_total_keV=p2t_keV,
        peak_to_total=p2t,
        tail_fraction_662=0.2,
        tail_slope_fwhm=1.0,
        escape_lines=(
            EscapeLine(xray_keV=23.17, edge_keV=26.71, fraction_at_edge=0.10, e_fold_keV=40.0),
            EscapeLine(xray_keV=27.47, edge_keV=31.81, fraction_at_edge=0.15, e_fold_keV=40.0),
        ),
        backscatter_fraction=0.04,
    )


@dataclass
class ExpectedSpectrum:
    """Expected counts per channel per second, in total and by component."""

    total_cps: np.ndarray
    components: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def total_rate_cps(self) -> float:
        return float(self.total_cps.sum())


def _gaussian_bins(edges: np.ndarray, mu: float, sigma: float) -> np.ndarray:
    return np.diff(ndtr((edges - mu) / sigma))


def _tail_bins(edges: np.ndarray, mu: float, sigma: float, beta: float) -> np.ndarray:
    """Bin areas of μ − (N(0, σ) + Exp(β)): a Gaussian with a low-energy exponential tail."""
    cdf = exponnorm.sf(mu - edges, beta / sigma, scale=sigma)
    return np.diff(cdf)


def _smear(
    detector: DetectorResponse, edges: np.ndarray, e_src: np.ndarray, w_src: np.ndarray
) -> np.ndarray:
    """Spread point weights at energies `e_src` over the channels with the resolution."""
    n = detector.n_channels
    keep = w_src > 0
    e_src, w_src = e_src[keep], w_src[keep]
    if e_src.size == 0:
        return np.zeros(n)
    sig = detector.sigma_keV(e_src)
    lo = np.clip(np.searchsorted(edges, e_src - _SMEAR_SIGMAS * sig) - 1, 0, n)
    hi = np.clip(np.searchsorted(edges, e_src + _SMEAR_SIGMAS * sig) + 1, 0, n)
    width = int((hi - lo).max()) + 1
    idx = np.minimum(lo[:, None] + np.arange(width + 1)[None, :], n)
    cdf = ndtr((edges[idx] - e_src[:, None]) / sig[:, None])
    contrib = np.diff(cdf, axis=1) * w_src[:, None]
    bins = idx[:, :-1]
    out = np.bincount(bins.ravel(), weights=contrib.ravel(), minlength=n + 1)
    return out[:n]


def _klein_nishina_electron(energy_keV: float, t_keV: np.ndarray) -> np.ndarray:
    """Klein–Nishina dσ/dT (arbitrary units) for electron kinetic energy T, 0 beyond T_max."""
    alpha = energy_keV / ELECTRON_MASS_KEV
    s = t_keV / energy_keV
    t_max = energy_keV * 2 * alpha / (1 + 2 * alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        one_minus = 1.0 - s
        d = 2.0 + s * s / (alpha * alpha * one_minus * one_minus) + s / one_minus * (s - 2 / alpha)
    return np.where((t_keV >= 0) & (t_keV <= t_max), d, 0.0)


def compton_edge_keV(energy_keV: float) -> float:
    """Maximum energy given to an electron by one Compton scatter."""
    alpha = energy_keV / ELECTRON_MASS_KEV
    return energy_keV * 2 * alpha / (1 + 2 * alpha)


def backscatter_keV(energy_keV: float, angle_rad: float = np.pi) -> float:
    """Energy of a photon scattered through `angle_rad` (π: the backscatter peak)."""
    alpha = energy_keV / ELECTRON_MASS_KEV
    return energy_keV / (1 + alpha * (1 - np.cos(angle_rad)))


def _line_response(
    detector: DetectorResponse, edges: np.ndarray, line: GammaLine
) -> dict[str, np.ndarray]:
    e = line.energy_keV
    detected = line.rate_cps * detector.efficiency_at(e)
    p2t = detector.peak_to_total_at(e)
    peak_area = detected * p2t
    sigma = float(detector.sigma_keV(e))
    escape = np.zeros(detector.n_channels)
    escaped_total = 0.0
    for esc in detector.escape_lines:
        frac = float(esc.fraction(np.asarray(e)))
        e_esc = e - esc.xray_keV
        if frac > 0 and e_esc > 0:
            escape += (
                peak_area * frac * _gaussian_bins(edges, e_esc, float(detector.sigma_keV(e_esc)))
            )
            escaped_total += frac
    full = peak_area * max(0.0, 1.0 - escaped_total)
    tail_frac = detector.tail_fraction(e)
    photopeak = full * (1.0 - tail_frac) * _gaussian_bins(edges, e, sigma)
    if tail_frac > 0:
        beta = detector.tail_slope_fwhm * float(detector.fwhm_keV(e))
        photopeak += full * tail_frac * _tail_bins(edges, e, sigma, beta)
    # Compton continuum: Klein–Nishina at the midpoints of 2 steps per channel, then smeared.
    t_max = compton_edge_keV(e)
    n_steps = max(64, int(2 * t_max / np.diff(edges).min()))
    t = (np.arange(n_steps) + 0.5) * (t_max / n_steps)
    w = _klein_nishina_electron(e, t)
    w = w / w.sum() * detected * (1.0 - p2t) if w.sum() > 0 else w
    compton = _smear(detector, edges, t, w)
    backscatter = np.zeros(detector.n_channels)
    if detector.backscatter_fraction > 0:
        cos_t = np.linspace(np.cos(np.deg2rad(110.0)), -1.0, 256)
        alpha = e / ELECTRON_MASS_KEV
        ratio = 1.0 / (1.0 + alpha * (1.0 - cos_t))
        kn = ratio**2 * (ratio + 1.0 / ratio - (1.0 - cos_t**2))
        wb = kn / kn.sum() * detected * detector.backscatter_fraction
        backscatter = _smear(detector, edges, e * ratio, wb)
    return {
        "photopeak": photopeak,
        "escape": escape,
        "compton": compton,
        "backscatter": backscatter,
    }


def expected_spectrum(
    detector: DetectorResponse,
    lines: Sequence[GammaLine],
    background: Background | None = None,
) -> ExpectedSpectrum:
    """Expected counts per channel per second for `lines` (+ `background`)."""
    edges = detector.channel_edges_keV()
    names = ("photopeak", "escape", "compton", "backscatter", "background")
    comps = {name: np.zeros(detector.n_channels) for name in names}
    all_lines = list(lines)
    if background is not None and background.k40_incident_cps > 0:
        all_lines.append(GammaLine(K40_KEV, background.k40_incident_cps))
    for line in all_lines:
        if line.rate_cps <= 0:
            continue
        for name, arr in _line_response(detector, edges, line).items():
            comps[name] += arr
    if background is not None and background.continuum_cps > 0:
        e0, emin = background.e_fold_keV, background.min_keV
        clipped = np.maximum(edges, emin)
        comps["background"] = background.continuum_cps * -np.diff(np.exp(-(clipped - emin) / e0))
    total = sum(comps.values(), np.zeros(detector.n_channels))
    return ExpectedSpectrum(total_cps=total, components=comps)


class EventSampler:
    """Draws detector events (arrival times and channels) from an expected spectrum.

    Poisson process: the number of events in a window is Poisson(total_rate · dt), arrival
    times are uniform order statistics within it, channels are independent draws from the
    spectrum shape. Deterministic for a seeded `numpy.random.Generator`.
    """

    def __init__(self, expected_cps: np.ndarray, rng: np.random.Generator) -> None:
        rates = np.asarray(expected_cps, dtype=float)
        if rates.ndim != 1 or np.any(~np.isfinite(rates)) or np.any(rates < 0):
            raise ValueError("expected spectrum must be a 1-D array of finite rates >= 0")
        self.total_rate_cps = float(rates.sum())
        cdf = np.cumsum(rates)
        self._cdf = cdf / cdf[-1] if cdf[-1] > 0 else cdf
        self._rng = rng

    def sample(self, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(arrival offsets in s, sorted, within [0, duration_s); channels as uint16)."""
        if duration_s < 0:
            raise ValueError(f"duration {duration_s} s must be >= 0")
        n = int(self._rng.poisson(self.total_rate_cps * duration_s)) if duration_s else 0
        if n == 0 or self.total_rate_cps == 0:
            return np.zeros(0), np.zeros(0, dtype=np.uint16)
        times = np.sort(self._rng.random(n)) * duration_s
        channels = np.searchsorted(self._cdf, self._rng.random(n), side="right")
        return times, np.minimum(channels, self._cdf.size - 1).astype(np.uint16)


class SpectrumBasis:
    """Unit responses of fixed line energies, so a new set of rates costs one dot product.

    Why: the world process re-sets rates for every emulated detector many times a second as the
    drones move; the spectrum shape per line does not change, only its scale.
    """

    def __init__(
        self,
        detector: DetectorResponse,
        energies_keV: Sequence[float],
        background: Background | None = None,
    ) -> None:
        self.detector = detector
        self.energies_keV = tuple(float(e) for e in energies_keV)
        units = [expected_spectrum(detector, [GammaLine(e, 1.0)]) for e in self.energies_keV]
        n = detector.n_channels
        self._unit = np.stack([u.total_cps for u in units]) if units else np.zeros((0, n))
        self._photopeak = np.array([u.components["photopeak"].sum() for u in units])
        self._background = (
            expected_spectrum(detector, [], background).total_cps
            if background is not None
            else np.zeros(detector.n_channels)
        )

    def detected_per_incident(self) -> np.ndarray:
        """Detected counts per incident photon of each line (all components)."""
        return self._unit.sum(axis=1)

    def photopeak_per_incident(self) -> np.ndarray:
        """Full-energy peak counts per incident photon of each line."""
        return self._photopeak

    @property
    def background_cps(self) -> float:
        return float(self._background.sum())

    def spectrum(self, rates_cps: Sequence[float], background_scale: float = 1.0) -> np.ndarray:
        """Expected counts per channel per second for incident line rates `rates_cps`."""
        rates = np.asarray(rates_cps, dtype=float)
        if rates.shape != (len(self.energies_keV),) or np.any(rates < 0):
            raise ValueError(f"need {len(self.energies_keV)} non-negative rates, got {rates}")
        if background_scale < 0:
            raise ValueError("background scale must be >= 0")
        return rates @ self._unit + background_scale * self._background
