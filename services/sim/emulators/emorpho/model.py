"""CLYC pulse model: gamma and thermal-neutron events as list-mode words. No I/O, no clock.

Physics and detector numbers (Barzilov et al. §2.2, docs/design.md §3):
- Gamma FWHM 5 % at 662 keV and 3.3 % at 1332 keV; between and beyond, the power law
  through those points, FWHM/E = 5 % · (E/662)^−0.594.
- Each gamma line deposits its full energy with the photofraction
  0.3 · (E/662)^−0.8 (a 1-inch crystal), otherwise a Compton electron drawn from the
  Klein–Nishina distribution up to the Compton edge; a falling exponential continuum
  (natural background, scattered radiation) fills the rest and reaches the neutron
  region, so the PSD window holds gammas as it does in the field.
- Thermal neutrons: one peak at 3.2 MeVee, 3 % FWHM.
- PSD ratio R (tail/total): Gaussian per population, μγ = 0.25, μn = 0.55; the widths
  at the neutron peak follow from the requested FOM (σγ = σn, FOM = Δμ/(2.355·Σσ)),
  and the gamma width grows towards low energy (photo-electron statistics) as
  σγ(E)² = σγ²·(0.8 + 0.2·3200 keV/E), capped at 0.2.
- Arrivals: Poisson; the digitiser is dead τ after each accepted event
  (non-paralysable), so accepted gaps are exactly τ + Exp(λ). Time stamps are ADC
  clocks of 25 ns modulo 2¹⁶.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from shared.devices.emorpho.listmode import ENERGY_PER_BIN
from shared.devices.emorpho.psd import FWHM_PER_SIGMA, NEUTRON_PEAK_KEVEE
from shared.devices.emorpho.timeline import CLOCK_NS, DEFAULT_DEAD_TIME_NS, ROLLOVER_CLOCKS

ELECTRON_MASS_KEV = 510.999
DEFAULT_LINES: tuple[tuple[float, float], ...] = (
    (661.657, 0.55),  # Cs-137 (Ba-137m)
    (1173.228, 0.15),  # Co-60
    (1332.492, 0.15),  # Co-60
    (1460.82, 0.10),  # K-40
    (2614.511, 0.05),  # Tl-208
)
"""(energy keV, relative intensity) of the default gamma line list."""


@dataclass(frozen=True)
class ClycModel:
    """Parameters of the emulated CLYC + eMorpho; defaults are the seed's detector."""

    kev_per_bin: float = 1.25
    lines: tuple[tuple[float, float], ...] = DEFAULT_LINES
    background_fraction: float = 0.3
    background_scale_keV: float = 1000.0
    lld_keV: float = 30.0
    fwhm_662: float = 0.05
    fwhm_exponent: float = math.log(0.033 / 0.05) / math.log(1332.492 / 661.657)
    neutron_peak_keVee: float = NEUTRON_PEAK_KEVEE
    neutron_fwhm_frac: float = 0.03
    fom: float = 2.3
    mu_gamma: float = 0.25
    mu_neutron: float = 0.55
    gamma_psd_floor: float = 0.8
    gamma_psd_cap: float = 0.2
    dead_time_ns: int = DEFAULT_DEAD_TIME_NS
    _line_cdfs: list[tuple[np.ndarray, np.ndarray]] = field(
        init=False, repr=False, compare=False, default_factory=list
    )

    def __post_init__(self) -> None:
        checks = {
            "gamma_psd_floor": 0 <= self.gamma_psd_floor <= 1,
            "kev_per_bin": self.kev_per_bin > 0,
            "fom": self.fom > 0,
            "background_fraction": 0 <= self.background_fraction <= 1,
            "mu_neutron > mu_gamma": self.mu_neutron > self.mu_gamma,
            "lines": all(e > 0 and w >= 0 for e, w in self.lines)
            and (sum(w for _, w in self.lines) > 0 or self.background_fraction == 1),
            "dead_time_ns": 0 <= self.dead_time_ns < ROLLOVER_CLOCKS * CLOCK_NS,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid CLYC model parameters: {', '.join(bad)}")
        for energy, _ in self.lines:
            self._line_cdfs.append(_compton_cdf(energy))

    @property
    def full_scale_keV(self) -> float:
        return 65535 / ENERGY_PER_BIN * self.kev_per_bin

    @property
    def psd_sigma_at_peak(self) -> float:
        """σγ = σn at the neutron peak that give the requested FOM."""
        return (self.mu_neutron - self.mu_gamma) / (FWHM_PER_SIGMA * self.fom) / 2.0

    def check_line_weights(self, line_weights: Sequence[float]) -> tuple[float, ...]:
        """Validated replacement intensities for `lines` (one per line, finite, >= 0)."""
        weights = tuple(float(w) for w in line_weights)
        if len(weights) != len(self.lines) or not all(math.isfinite(w) and w >= 0 for w in weights):
            raise ValueError(f"need {len(self.lines)} finite line weights >= 0, got {weights}")
        return weights

    def fwhm_keV(self, energy_keV: np.ndarray) -> np.ndarray:
        rel = self.fwhm_662 * (np.maximum(energy_keV, 1.0) / 661.657) ** self.fwhm_exponent
        return np.minimum(rel, 0.5) * energy_keV


def _compton_cdf(energy_keV: float, n: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Klein–Nishina electron-energy CDF on [0, Compton edge] as (cdf, T) grids."""
    eps = energy_keV / ELECTRON_MASS_KEV
    t_edge = energy_keV * 2 * eps / (1 + 2 * eps)
    t = np.linspace(0.0, t_edge, n)
    s = t / energy_keV
    with np.errstate(divide="ignore", invalid="ignore"):
        dsdt = 2 + s**2 / (eps**2 * (1 - s) ** 2) + s / (1 - s) * (s - 2 / eps)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dsdt[1:] + dsdt[:-1]) * np.diff(t))])
    return cdf / cdf[-1], t


@dataclass(slots=True)
class Events:
    """A batch of accepted events: list-mode words plus the truth for tests."""

    energy: np.ndarray
    short_sum: np.ndarray
    time_raw: np.ndarray
    t_ns: np.ndarray
    is_neutron: np.ndarray

    def __len__(self) -> int:
        return int(self.energy.size)


def _sample_gamma_energy(
    model: ClycModel,
    rng: np.random.Generator,
    n: int,
    line_weights: Sequence[float] | None = None,
) -> np.ndarray:
    """Deposited energies (keV, before resolution) of n gamma events.

    `line_weights` replaces the model's line intensities (same order as `model.lines`): the
    world sets them from the mix of sources a drone sees where it is.
    """
    own = [w for _, w in model.lines] if line_weights is None else list(line_weights)
    weights = np.array([*own, 0.0], dtype=float)
    if weights[:-1].sum() > 0:
        weights *= (1.0 - model.background_fraction) / weights[:-1].sum()
    weights[-1] = model.background_fraction
    which = rng.choice(weights.size, size=n, p=weights / weights.sum())
    out = np.empty(n)
    for k, (energy, _) in enumerate(model.lines):
        idx = np.nonzero(which == k)[0]
        if idx.size == 0:
            continue
        pf = min(1.0, 0.3 * (energy / 661.657) ** -0.8)
        photo = rng.random(idx.size) < pf
        cdf, t = model._line_cdfs[k]
        compton = np.interp(rng.random(idx.size), cdf, t)
        out[idx] = np.where(photo, energy, compton)
    bg = np.nonzero(which == weights.size - 1)[0]
    if bg.size:
        lo, hi = model.lld_keV, model.full_scale_keV
        scale = model.background_scale_keV
        u = rng.random(bg.size)
        span = 1.0 - math.exp(-(hi - lo) / scale)
        out[bg] = lo - scale * np.log1p(-u * span)
    return out


def _sample(
    model: ClycModel,
    rng: np.random.Generator,
    is_neutron: np.ndarray,
    line_weights: Sequence[float] | None = None,
) -> tuple:
    """Measured energy (keV) and PSD ratio for each event, redrawing gammas below LLD."""
    n = is_neutron.size
    energy = np.empty(n)
    nn = int(is_neutron.sum())
    sig_n = model.neutron_fwhm_frac * model.neutron_peak_keVee / FWHM_PER_SIGMA
    energy[is_neutron] = rng.normal(model.neutron_peak_keVee, sig_n, nn)
    todo = np.nonzero(~is_neutron)[0]
    while todo.size:
        dep = _sample_gamma_energy(model, rng, todo.size, line_weights)
        meas = dep + rng.normal(0.0, 1.0, todo.size) * model.fwhm_keV(dep) / FWHM_PER_SIGMA
        energy[todo] = meas
        todo = todo[meas < model.lld_keV]
    sigma0 = model.psd_sigma_at_peak
    sig_r = np.where(
        is_neutron,
        sigma0,
        np.minimum(
            sigma0
            * np.sqrt(
                model.gamma_psd_floor
                + (1.0 - model.gamma_psd_floor) * model.neutron_peak_keVee / np.maximum(energy, 1.0)
            ),
            model.gamma_psd_cap,
        ),
    )
    mu_r = np.where(is_neutron, model.mu_neutron, model.mu_gamma)
    r = np.clip(mu_r + sig_r * rng.standard_normal(n), 0.0, 1.0)
    return energy, r


def to_words(model: ClycModel, energy_keV: np.ndarray, r: np.ndarray) -> tuple:
    """(energy, short_sum) uint16 words; energies beyond full scale saturate."""
    e_word = np.clip(np.rint(energy_keV / model.kev_per_bin * ENERGY_PER_BIN), 1, 65535)
    s_word = np.clip(np.rint(e_word * (1.0 - r)), 0, e_word)
    return e_word.astype(np.uint16), s_word.astype(np.uint16)


class EventSource:
    """Generates accepted events interval by interval, with rates changeable between calls.

    Exact across calls: by memorylessness, restarting the Poisson process at the
    end of each interval (or when the digitiser comes alive again) changes nothing.
    """

    def __init__(self, model: ClycModel, rng: np.random.Generator, t0_ns: float = 0.0) -> None:
        self.model = model
        self.rng = rng
        self._t_now = float(t0_ns)
        self._t_live = float(t0_ns)

    @property
    def t_now_ns(self) -> float:
        return self._t_now

    def advance(
        self,
        t_end_ns: float,
        gamma_cps: float,
        neutron_cps: float,
        line_weights: Sequence[float] | None = None,
    ) -> Events:
        """Events accepted in [now, t_end) at the given incident rates (and gamma line mix)."""
        if gamma_cps < 0 or neutron_cps < 0 or not math.isfinite(gamma_cps + neutron_cps):
            raise ValueError(f"rates must be finite and >= 0: {gamma_cps}, {neutron_cps}")
        rate = (gamma_cps + neutron_cps) * 1e-9  # per ns
        start = max(self._t_now, self._t_live)
        tau = float(self.model.dead_time_ns)
        times: list[np.ndarray] = []
        if rate > 0 and t_end_ns > start:
            t = start
            while True:
                expect = (t_end_ns - t) / (tau + 1.0 / rate)
                n = int(expect + 5.0 * math.sqrt(expect) + 16)
                gaps = self.rng.exponential(1.0 / rate, n)
                gaps[1:] += tau
                chunk = t + np.cumsum(gaps)
                inside = chunk[chunk < t_end_ns]
                times.append(inside)
                if inside.size < n:
                    break
                t = float(inside[-1]) + tau  # live again; next gap is a plain Exp(λ)
        t_ns = np.concatenate(times) if times else np.empty(0)
        if t_ns.size:
            self._t_live = float(t_ns[-1]) + tau
        self._t_now = max(self._t_now, float(t_end_ns))
        if not t_ns.size:  # the draws below would take no random numbers: skip their cost
            empty = np.empty(0, dtype=np.uint16)
            return Events(empty, empty, empty, t_ns, np.empty(0, dtype=bool))
        is_neutron = self.rng.random(t_ns.size) < (
            neutron_cps / (gamma_cps + neutron_cps) if rate > 0 else 0.0
        )
        energy_keV, r = _sample(self.model, self.rng, is_neutron, line_weights)
        e_word, s_word = to_words(self.model, energy_keV, r)
        clocks = np.floor(t_ns / CLOCK_NS).astype(np.int64)
        time_raw = (clocks & (ROLLOVER_CLOCKS - 1)).astype(np.uint16)
        return Events(e_word, s_word, time_raw, t_ns, is_neutron)
