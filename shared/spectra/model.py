"""The spectrum model: counts per channel, times, energy calibration and resolution.

Everything here is plain data plus small pure functions. Channel coordinates follow the
N42/SpecUtils convention: channel ``i`` spans ``[i, i + 1)`` and the calibration polynomial
maps that edge coordinate to keV, so the energy of the centre of channel ``i`` is
``E(i + 0.5)``. Keeping one convention avoids the classic half-channel offset between files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from shared.spectra.units import ELECTRON_REST_ENERGY_KEV

__all__ = [
    "EnergyCalibration",
    "ResolutionModel",
    "Spectrum",
    "backscatter_keV",
    "compton_edge_keV",
]


def compton_edge_keV(energy_keV: float) -> float:
    """Maximum energy one Compton scatter deposits from a photon of ``energy_keV``: where a
    line's continuum ends (synthetic spectra draw it, identification labels the lobe the
    search makes of its step)."""
    return energy_keV * (1.0 - 1.0 / (1.0 + 2.0 * energy_keV / ELECTRON_REST_ENERGY_KEV))


def backscatter_keV(energy_keV: float) -> float:
    """Energy of a photon of ``energy_keV`` scattered through 180° (the backscatter peak)."""
    return energy_keV / (1.0 + 2.0 * energy_keV / ELECTRON_REST_ENERGY_KEV)


@dataclass(frozen=True)
class EnergyCalibration:
    """Polynomial energy calibration E(x) = Σ c_k x^k (keV), x in channel-edge coordinates.

    ``deviation_pairs`` are N42-2012/SpecUtils non-linear deviation pairs (energy, offset
    keV): the offset, interpolated with a natural cubic spline at the polynomial's energy,
    is added to it.
    """

    coeffs: tuple[float, ...]
    deviation_pairs: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        pairs = tuple((float(e), float(d)) for e, d in self.deviation_pairs)
        if pairs:
            e = np.array([p[0] for p in pairs])
            if not (np.all(np.isfinite(e)) and np.all(np.diff(e) > 0)):
                raise ValueError(f"deviation pair energies must increase: {pairs}")
            if not all(math.isfinite(p[1]) for p in pairs):
                raise ValueError(f"deviation pair offsets must be finite: {pairs}")
        object.__setattr__(self, "deviation_pairs", pairs)
        coeffs = tuple(float(c) for c in self.coeffs)
        if not 1 <= len(coeffs) <= 6:
            raise ValueError(f"energy calibration needs 1..6 coefficients, got {len(coeffs)}")
        if not all(math.isfinite(c) for c in coeffs):
            raise ValueError(f"energy calibration coefficients must be finite: {coeffs}")
        if len(coeffs) < 2 or coeffs[1] <= 0.0:
            raise ValueError(f"energy calibration needs a positive linear gain: {coeffs}")
        object.__setattr__(self, "coeffs", coeffs)
        # Derivative coefficients, computed once: slope() runs in every fit.
        object.__setattr__(self, "_deriv", tuple(float(k) * c for k, c in enumerate(coeffs) if k))

    @classmethod
    def linear(cls, gain_keV_per_ch: float, offset_keV: float = 0.0) -> EnergyCalibration:
        """E = offset + gain·x."""
        return cls((offset_keV, gain_keV_per_ch))

    def energy(self, x: np.ndarray | float) -> np.ndarray:
        """Energy (keV) at channel-edge coordinate ``x``."""
        e = _horner(np.asarray(x, dtype=float), self.coeffs)
        if self.deviation_pairs:
            e = e + _deviation(self.deviation_pairs, e, 0)
        return e

    def slope(self, x: np.ndarray | float) -> np.ndarray:
        """dE/dx (keV per channel) at ``x``."""
        xx = np.asarray(x, dtype=float)
        s = _horner(xx, self._deriv)
        if self.deviation_pairs:
            e = _horner(xx, self.coeffs)
            s = s * (1.0 + _deviation(self.deviation_pairs, e, 1))
        return s

    def centers_keV(self, n_channels: int) -> np.ndarray:
        """Energy of each channel centre."""
        return self.energy(np.arange(n_channels) + 0.5)

    def edges_keV(self, n_channels: int) -> np.ndarray:
        """Energy of the n + 1 channel edges."""
        return self.energy(np.arange(n_channels + 1, dtype=float))

    def channel(self, energy_keV: np.ndarray | float, n_channels: int) -> np.ndarray:
        """Inverse: fractional channel-edge coordinate of ``energy_keV``.

        Closed form for linear and quadratic calibrations (the root on the increasing
        branch); higher orders interpolate on the channel edges, which is accurate to far
        below a channel for the small higher-order terms real detectors have.
        """
        e = np.asarray(energy_keV, dtype=float)
        c = self.coeffs + (0.0,) * max(0, 3 - len(self.coeffs))
        if len(self.coeffs) <= 3 and not self.deviation_pairs:
            c0, c1, c2 = c[0], c[1], c[2]
            if c2 == 0.0:
                return (e - c0) / c1
            disc = np.maximum(c1 * c1 + 4.0 * c2 * (e - c0), 0.0)
            # (−c1 + √disc)/(2·c2), written to stay exact when c2 is tiny.
            return 2.0 * (e - c0) / (c1 + np.sqrt(disc))
        edges = self.edges_keV(n_channels)
        return np.interp(e, edges, np.arange(n_channels + 1, dtype=float))

    def corrected(self, gain: float, offset_keV: float = 0.0) -> EnergyCalibration:
        """Calibration after a drift correction E' = gain·E + offset."""
        coeffs = [gain * c for c in self.coeffs]
        coeffs[0] += offset_keV
        pairs = tuple((gain * e + offset_keV, gain * d) for e, d in self.deviation_pairs)
        return EnergyCalibration(tuple(coeffs), pairs)

    def is_monotonic(self, n_channels: int) -> bool:
        """True when energy strictly increases across all channel edges."""
        return bool(np.all(np.diff(self.edges_keV(n_channels)) > 0))


def _horner(x: np.ndarray, coeffs: tuple[float, ...]) -> np.ndarray:
    """Σ c_k x^k, the same operations as numpy's ``polyval`` without its per-call overhead
    (the calibration is evaluated several times in every analysis)."""
    y = coeffs[-1] + x * 0.0
    for c in coeffs[-2::-1]:
        y = c + y * x
    return y


@lru_cache(maxsize=64)
def _deviation_spline(pairs: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Knots and per-interval coefficients (a, b, c, d) of the natural cubic spline.

    On interval i, S(e) = a + b·t + c·t² + d·t³ with t = e − e_i. The second derivatives
    M_i solve the usual tridiagonal system with M_0 = M_n = 0 (natural ends); a dense solve
    is fine for the handful of pairs a calibration has, and the result is cached. Written in
    numpy rather than with ``scipy.interpolate.CubicSpline`` (same spline) because that
    import costs an onboard service ~50 MB of memory.
    """
    e = np.array([p[0] for p in pairs])
    d = np.array([p[1] for p in pairs])
    h = np.diff(e)
    slope = np.diff(d) / h
    n = e.size
    m2 = np.zeros(n)
    if n > 2:
        a = np.zeros((n - 2, n - 2))
        i = np.arange(n - 2)
        a[i, i] = 2.0 * (h[:-1] + h[1:])
        a[i[1:], i[:-1]] = h[1:-1]
        a[i[:-1], i[1:]] = h[1:-1]
        m2[1:-1] = np.linalg.solve(a, 6.0 * np.diff(slope))
    coef = np.stack(
        [
            d[:-1],
            slope - h * (2.0 * m2[:-1] + m2[1:]) / 6.0,
            0.5 * m2[:-1],
            np.diff(m2) / (6.0 * h),
        ]
    )
    return e, coef


def _deviation(pairs: tuple[tuple[float, float], ...], e: np.ndarray, nu: int) -> np.ndarray:
    """Deviation offset (nu = 0) or its derivative (nu = 1) at polynomial energy ``e``.

    A natural cubic spline through the pairs, as SpecUtils does; outside the pairs the end
    offset holds (derivative 0).
    """
    if len(pairs) < 2:
        return np.full(np.shape(e), pairs[0][1] if nu == 0 else 0.0)
    knots, coef = _deviation_spline(pairs)
    e = np.asarray(e, dtype=float)
    i = np.minimum(np.maximum(np.searchsorted(knots, e, side="right") - 1, 0), knots.size - 2)
    t = e - knots[i]
    a, b, c, d = coef[:, i]
    inside = (e >= knots[0]) & (e <= knots[-1])
    if nu == 1:
        return np.where(inside, b + t * (2.0 * c + 3.0 * t * d), 0.0)
    ends = np.where(e < knots[0], pairs[0][1], pairs[-1][1])
    return np.where(inside, a + t * (b + t * (c + t * d)), ends)


@dataclass(frozen=True)
class ResolutionModel:
    """FWHM(E) = √(a + b·E + c·E²) keV; the usual noise + statistics + drift form."""

    a_keV2: float
    b_keV: float
    c: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.a_keV2, self.b_keV, self.c)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"resolution coefficients must be finite: {vals}")
        if self.fwhm_keV(662.0) <= 0.0:
            raise ValueError(f"resolution model gives no positive FWHM at 662 keV: {vals}")

    def fwhm_keV(self, energy_keV: np.ndarray | float) -> np.ndarray:
        """FWHM in keV at ``energy_keV`` (floored at a tiny positive value)."""
        e = np.asarray(energy_keV, dtype=float)
        var = self.a_keV2 + self.b_keV * e + self.c * e * e
        return np.sqrt(np.maximum(var, 1e-6))

    def fwhm_at_keV(self, energy_keV: float) -> float:
        """``fwhm_keV`` at one energy in plain floats (same value): per-peak rules call it
        a few hundred times per spectrum, where numpy's per-call cost would dominate."""
        var = self.a_keV2 + self.b_keV * energy_keV + self.c * energy_keV * energy_keV
        return math.sqrt(max(var, 1e-6))

    def scaled_to(self, fwhm_662_keV: float) -> ResolutionModel:
        """Same shape, scaled so that FWHM(662 keV) equals ``fwhm_662_keV``."""
        if not (math.isfinite(fwhm_662_keV) and fwhm_662_keV > 0.0):
            raise ValueError(f"FWHM at 662 keV must be positive, got {fwhm_662_keV}")
        k = (fwhm_662_keV / float(self.fwhm_keV(662.0))) ** 2
        return ResolutionModel(self.a_keV2 * k, self.b_keV * k, self.c * k)

    @classmethod
    def from_points(
        cls, energies_keV: Sequence[float], fwhms_keV: Sequence[float]
    ) -> ResolutionModel:
        """Model through one point (statistics only, b·E) or two points.

        Two points give a + b·E when that keeps a ≥ 0 (noise cannot be negative), otherwise
        b·E + c·E² (the width grows faster than √E, as in scintillators).
        """
        e = np.asarray(energies_keV, dtype=float)
        f = np.asarray(fwhms_keV, dtype=float)
        if e.size == 1:
            return cls(0.0, float(f[0] ** 2 / e[0]))
        if e.size == 2:
            b = (f[1] ** 2 - f[0] ** 2) / (e[1] - e[0])
            a = f[0] ** 2 - b * e[0]
            if a >= 0.0:
                return cls(float(a), float(b))
            m = np.array([[e[0], e[0] ** 2], [e[1], e[1] ** 2]])
            b, c = np.linalg.solve(m, f**2)
            return cls(0.0, float(b), float(c))
        raise ValueError("from_points takes one or two points; use fit for more")


@dataclass
class Spectrum:
    """One gamma spectrum: counts per channel and how it was taken.

    ``calibration`` or ``resolution`` may be None when the source did not say; the analysis
    then estimates what it needs and says so. ``detector_kind`` is a hint from the file
    (e.g. "HPGe", "CsI") used to pick a preset when the caller gives none.
    """

    counts: np.ndarray
    live_time_s: float
    real_time_s: float
    start_t_ns: int | None = None
    calibration: EnergyCalibration | None = None
    resolution: ResolutionModel | None = None
    detector_kind: str | None = None
    title: str = ""
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        counts = np.asarray(self.counts, dtype=float)
        if counts.ndim != 1 or counts.size < 16:
            raise ValueError(f"counts must be 1-D with at least 16 channels, got {counts.shape}")
        if not np.all(np.isfinite(counts)) or np.any(counts < 0):
            raise ValueError("counts must be finite and non-negative")
        if not (math.isfinite(self.live_time_s) and self.live_time_s >= 0.0):
            raise ValueError(f"live time must be finite and >= 0, got {self.live_time_s}")
        if not (math.isfinite(self.real_time_s) and self.real_time_s >= 0.0):
            raise ValueError(f"real time must be finite and >= 0, got {self.real_time_s}")
        self.counts = counts

    @property
    def n_channels(self) -> int:
        return int(self.counts.size)

    def energies_keV(self) -> np.ndarray:
        """Channel-centre energies; requires a calibration."""
        if self.calibration is None:
            raise ValueError("spectrum has no energy calibration")
        return self.calibration.centers_keV(self.n_channels)

    def with_calibration(self, calibration: EnergyCalibration) -> Spectrum:
        return replace(self, calibration=calibration)

    def with_resolution(self, resolution: ResolutionModel | None) -> Spectrum:
        return replace(self, resolution=resolution)
