"""The library's lines prepared for one detector setup, cached.

Everything about the lines that depends only on the detector preset, resolution,
calibration and channel count — not on the spectrum — is built once per setup (onboard it
never changes): the expected response of each line, its match window, its Currie windows,
and per usable energy range the strong lines and the lines that can be missed.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from itertools import pairwise
from typing import NamedTuple

import numpy as np

from shared.spectra.currie import currie_geometry
from shared.spectra.identify.rules import (
    HIDE_WINDOW_FWHM,
    LOW_GAMMA_KEV,
    LOW_GAMMA_MISS_WEIGHT,
    MATCH_HALF_FWHM,
    MATCH_MAX_FWHM,
    NORM_MIN_PEAKS,
    STRONG_LINE_SHARE,
    XRAY_RESPONSE_WEIGHT,
)
from shared.spectra.library import LineLibrary
from shared.spectra.model import EnergyCalibration, ResolutionModel
from shared.spectra.presets import DetectorPreset

__all__ = ["LineInfo", "LineRows", "LineTable", "UsableLines", "clear_cache", "line_table"]

LLD_MARGIN_FWHM = 2.0
"""Lines are usable from two FWHM (at 50 keV) above the first channel's energy..."""
LLD_FWHM_AT_KEV = 50.0
TOP_MARGIN_FWHM_AT_KEV = 3000.0
"""...up to one FWHM (at 3 MeV) below the last channel's upper edge."""
MAX_TABLES = 16  # setups cached (a service has one; the CLI a few per run)
MAX_RANGES = 8  # usable ranges cached per setup (the search floor rarely changes)


class LineInfo(NamedTuple):
    """What matching needs of one line, in plain floats."""

    nuclide: int
    response: float  # r = intensity × efficiency (× the x-ray weight)
    window_keV: float  # match window without the centroid-uncertainty term
    is_xray: bool
    is_gamma: bool


class LineRows(NamedTuple):
    """Per-line floats of the missed-line test, rows of one array so that selecting lines
    (``LineRows(*table.rows[:, sel])``) is one indexing operation."""

    hide_window_keV: np.ndarray  # how near a peak must be for the line to hide in it
    response: np.ndarray  # r
    miss_response: np.ndarray  # r × the miss weight (0 for x-rays)
    n_roi: np.ndarray  # Currie ROI channels
    n_sides: np.ndarray  # Currie side-window channels
    one_plus: np.ndarray  # Currie variance factor 1 + n_roi / n_sides
    twice_response: np.ndarray  # 2r: the miss ramp's slope is 2r / L_D


@dataclass(frozen=True)
class UsableLines:
    """The lines in the usable range (from a lowest usable energy up); "strong": at least
    ``STRONG_LINE_SHARE`` of its nuclide's strongest response in range."""

    window_keV: np.ndarray  # per line its match window, -inf out of range (never matches)
    need: list[float]  # per nuclide: peaks a NORM hypothesis must account for (as > need)
    strong_norm: list[bool]  # per line: strong, of a NORM nuclide
    strong_ambient: list[bool]  # per line: strong, of an ambient (NORM chain) nuclide
    strong: list[bool]  # per line: strong
    missable: list[np.ndarray]  # per nuclide: its lines that can be missed


@dataclass(frozen=True)
class LineTable:
    """The library's lines for one setup, grouped by nuclide (each nuclide's lines one
    contiguous run, in the library's nuclide order)."""

    energy: np.ndarray  # keV
    nuclide: np.ndarray  # index into the library's names, ascending
    n_nuclides: int
    not_annihilation: np.ndarray  # kind != "a"
    window_keV: np.ndarray  # match window without the centroid-uncertainty term
    info: list[LineInfo]
    below_top: np.ndarray  # E ≤ the last usable energy
    fwhm: np.ndarray  # keV
    rows: np.ndarray  # (len(LineRows._fields), lines), see LineRows
    roi: np.ndarray  # (4, lines) ints: Currie ROI lo, side-window lo, ROI hi, side-window hi
    e_lo_keV: float  # lowest usable energy before the search floor is applied
    window_511_keV: float  # match window at 511 keV without the uncertainty term
    background_keV: list[float]  # the library's environmental lines, ascending
    background_label: tuple[str | None, ...]  # their labels, None where not for this detector
    line_norm: np.ndarray  # per line: of a NORM nuclide
    line_ambient: np.ndarray  # per line: of an ambient nuclide
    is_norm: list[bool]  # per nuclide
    runs: list[int]  # per nuclide and one more: where each nuclide's run of lines begins
    energy_l: list[float]  # ``energy`` and the response row as lists, for the claims
    response_l: list[float]
    miss_response_l: list[float]  # the ``miss_response`` row as a list, for the rescoring
    ranges: dict[float, UsableLines]  # by lowest usable energy

    def usable(self, e_lo_keV: float) -> UsableLines:
        """The lines in the usable range from ``e_lo_keV`` up (cached)."""
        got = self.ranges.get(e_lo_keV)
        if got is None:
            if len(self.ranges) >= MAX_RANGES:
                self.ranges.clear()
            got = self.ranges[e_lo_keV] = _usable_lines(self, e_lo_keV)
        return got


def match_window(resolution: ResolutionModel, e: np.ndarray, rel: float) -> np.ndarray:
    """Match windows (keV) at energies ``e`` without the centroid-uncertainty term: half a
    FWHM plus the calibration error, at most 1.5 FWHM (the per-peak float form is
    ``labels.match_window_keV``)."""
    f = resolution.fwhm_keV(e)
    return np.minimum(MATCH_HALF_FWHM * f + rel * e, MATCH_MAX_FWHM * f)


_RESPONSE = LineRows._fields.index("response")
_MISS_RESPONSE = LineRows._fields.index("miss_response")


def _usable_lines(table: LineTable, e_lo_keV: float) -> UsableLines:
    in_range = (table.energy >= e_lo_keV) & table.below_top
    nuc = table.nuclide
    r = np.where(in_range, table.rows[_RESPONSE], 0.0)  # responses are > 0: 0 never is the max
    r_max = np.zeros(table.n_nuclides)
    np.maximum.at(r_max, nuc, r)
    strong = in_range & (r >= STRONG_LINE_SHARE * r_max[nuc])
    n_strong = np.bincount(nuc[strong], minlength=table.n_nuclides)
    # A chain that should show several strong lines must account for at least two peaks
    # (counted against ``need`` with ">=": n − 0.5 keeps the comparison off exact ties).
    need = (np.minimum(n_strong, NORM_MIN_PEAKS) - 0.5).tolist()
    # A line is missed only where a peak could have been found: a FWHM above the search
    # floor, which sits on the LLD hump (Ba-133 81 keV at the top of a CsI unit's hump,
    # counted as a strong missing line, left its 356 keV peak to I-131); and never an x-ray
    # (miss weight 0).
    can_miss = (
        in_range & (table.energy >= e_lo_keV + table.fwhm) & (table.rows[_MISS_RESPONSE] > 0)
    ).nonzero()[0]
    bounds = nuc[can_miss].searchsorted(np.arange(table.n_nuclides + 1))
    return UsableLines(
        np.where(in_range, table.window_keV, -np.inf),
        need,
        (strong & table.line_norm).tolist(),
        (strong & table.line_ambient).tolist(),
        strong.tolist(),
        [can_miss[s:e] for s, e in pairwise(bounds.tolist())],
    )


def _build(
    lib: LineLibrary,
    preset: DetectorPreset,
    resolution: ResolutionModel,
    calibration: EnergyCalibration,
    n_ch: int,
    rel: float,
) -> LineTable:
    # Lines grouped by nuclide (parse_library makes them so; a hand-built library may not):
    # identification takes each nuclide's lines as one contiguous run.
    order = np.argsort(lib.line_nuclide, kind="stable")
    e = lib.line_energy_keV[order]
    kind = lib.line_kind[order]
    f = resolution.fwhm_keV(e)
    is_x = kind == "x"
    r = lib.line_intensity[order] * preset.efficiency(e) * np.where(is_x, XRAY_RESPONSE_WEIGHT, 1.0)
    # Missing x-rays prove nothing (encapsulation, housings and the LLD eat them), and
    # missing low-energy gammas little: they are evidence when seen, penalties only weakly.
    miss = np.where(is_x, 0.0, np.where(e < LOW_GAMMA_KEV, LOW_GAMMA_MISS_WEIGHT, 1.0))
    roi, n_roi, n_sides, one_plus = currie_geometry(calibration, n_ch, e, f)
    window = match_window(resolution, e, rel)
    window.setflags(write=False)
    nuclide = lib.line_nuclide[order]
    rows = np.stack(
        LineRows(
            hide_window_keV=HIDE_WINDOW_FWHM * f,
            response=r,
            miss_response=r * miss,
            n_roi=n_roi,
            n_sides=n_sides,
            one_plus=one_plus,
            twice_response=2.0 * r,
        )
    )
    rows.setflags(write=False)
    e_lo = float(calibration.energy(0.0)) + LLD_MARGIN_FWHM * float(
        resolution.fwhm_keV(LLD_FWHM_AT_KEV)
    )
    e_hi = float(calibration.energy(float(n_ch))) - float(
        resolution.fwhm_keV(TOP_MARGIN_FWHM_AT_KEV)
    )
    return LineTable(
        energy=e,
        nuclide=nuclide,
        n_nuclides=len(lib.names),
        not_annihilation=kind != "a",
        window_keV=window,
        info=[
            LineInfo(*v)
            for v in zip(
                nuclide.tolist(),
                r.tolist(),
                window.tolist(),
                is_x.tolist(),
                (kind == "g").tolist(),
                strict=True,
            )
        ],
        below_top=e <= e_hi,
        fwhm=f,
        rows=rows,
        roi=roi,
        e_lo_keV=e_lo,
        window_511_keV=float(match_window(resolution, np.array([511.0]), rel)[0]),
        background_keV=lib.background_keV.tolist(),
        # Ge(n,n') and Ge activation lines are HPGe-only.
        background_label=tuple(
            None if "HPGe" in label and preset.name != "hpge" else label
            for label in lib.background_label
        ),
        line_norm=lib.is_norm[nuclide],
        line_ambient=lib.is_ambient[nuclide],
        is_norm=lib.is_norm.tolist(),
        runs=nuclide.searchsorted(np.arange(len(lib.names) + 1)).tolist(),
        energy_l=e.tolist(),
        response_l=r.tolist(),
        miss_response_l=(r * miss).tolist(),
        ranges={},
    )


class _Cache:
    """Tables by setup, least recently used first out; a library is keyed by identity and
    kept alive with its table. The last table is returned by identity of its inputs (one
    setup onboard: the same objects call after call, no key hashing)."""

    def __init__(self) -> None:
        self.tables: OrderedDict[tuple, tuple[LineLibrary, LineTable]] = OrderedDict()
        self.lock = threading.Lock()  # services may analyse from more than one thread
        # The last table with the objects it was built for, swapped in one store so that
        # threads see either the old or the new one whole.
        self.last: tuple | None = None

    def get(
        self,
        lib: LineLibrary,
        preset: DetectorPreset,
        resolution: ResolutionModel,
        calibration: EnergyCalibration,
        n_ch: int,
        rel: float,
    ) -> LineTable:
        last = self.last
        if (
            last is not None
            and last[0] is lib
            and last[1] is preset
            and last[2] is resolution
            and last[3] is calibration
            and last[4] == n_ch
            and last[5] == rel
        ):
            return last[6]
        key = (id(lib), preset, resolution, calibration, n_ch, rel)
        with self.lock:
            hit = self.tables.get(key)
            if hit is not None and hit[0] is lib:
                self.tables.move_to_end(key)
                self.last = (lib, preset, resolution, calibration, n_ch, rel, hit[1])
                return hit[1]
        table = _build(lib, preset, resolution, calibration, n_ch, rel)
        with self.lock:
            self.tables[key] = (lib, table)
            while len(self.tables) > MAX_TABLES:
                self.tables.popitem(last=False)
        self.last = (lib, preset, resolution, calibration, n_ch, rel, table)
        return table

    def clear(self) -> None:
        with self.lock:
            self.tables.clear()
            self.last = None


_CACHE = _Cache()
line_table = _CACHE.get
clear_cache = _CACHE.clear
