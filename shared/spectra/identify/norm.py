"""The ambient background (NORM) first, and jointly.

The NORM chains present (K-40, the Ra-226 and Th-232 chains, Be-7) share peaks at
scintillator resolution (Pb-214 352 / Ac-228 338, Bi-214 609 / Tl-208 583, Ac-228 911 /
Bi-214 934 keV), so their activities are fitted together and each peak keeps only what the
chains together leave. Claimed one chain at a time, Th-232 took 351/605 keV and left Bi-214
1120 keV to Zn-65, and a U chain at 0.37 (295 keV lost beside 352) left Pb-214 352 keV to
I-131. A chain claims even when its own confidence is below the reporting threshold (it is
not reported then): background is always there, so a line it explains is no evidence for a
threat alone.

In plain floats over the peaks the chains touch: a few chains and peaks, where numpy's
per-call cost would dominate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from shared.spectra.identify.claims import Residual
from shared.spectra.identify.rules import (
    AREA_AGREEMENT,
    CANDIDATE_SHARE,
    NORM_OVERPREDICTION,
    NORM_OVERPREDICTION_SIGMA,
)
from shared.spectra.identify.scoring import Matches
from shared.spectra.identify.table import LineTable, UsableLines

__all__ = [
    "BackgroundClaims",
    "chains_present",
    "claim_background",
    "nnls_small",
    "norm_claims",
    "norm_explained",
    "solve_small",
]

SINGULAR_REL = 1e-12
"""A small system is singular when its determinant (or pivot) is below 1e-12 of its scale."""


class BackgroundClaims(NamedTuple):
    """What the background leaves: the chains fitted, those reported (nuclide, confidence,
    (line, peak) pairs used), the residual peak areas after their claims, and per matched
    line of a source whether the background explains its peak as well (see
    ``norm_explained``)."""

    chains: list[int]
    accepted: list[tuple[int, float, list[tuple[int, int]]]]
    areas: list[float]
    norm_line: dict[int, bool]


def claim_background(
    matches: Matches,
    table: LineTable,
    usable: UsableLines,
    weight: list[float],
    conf: list[float],
    scored: Residual,
    inv_var: list[float],
    min_confidence: float,
    margin_keV: list[float],
) -> BackgroundClaims:
    """The NORM chains present claim, jointly, the area they predict on each peak (the whole
    peak where it agrees within ``AREA_AGREEMENT``); those at or above ``min_confidence``
    are reported. ``weight``, ``conf``: per nuclide its first ranking weight and
    confidence; ``scored``: the residual they were scored at (the peaks as fitted);
    ``margin_keV`` per peak as in ``norm_explained``."""
    cells, matched_on = matches.cells, matches.matched_on
    n_pk = len(scored.areas)
    norm_peak = [False] * n_pk
    strong_norm, strong_ambient = usable.strong_norm, usable.strong_ambient
    strong_peaks: dict[int, set[int]] = {}  # per chain the peaks of its strong lines
    for n, pairs in matched_on.items():
        for li, p in pairs:
            if strong_norm[li]:
                norm_peak[p] = True
            if strong_ambient[li]:
                strong_peaks.setdefault(n, set()).add(p)
    need = usable.need
    norm_line = norm_explained(matches, table, norm_peak, margin_keV)
    chains = chains_present(cells, strong_peaks, weight, need, conf, min_confidence)
    if not chains:
        return BackgroundClaims(chains, [], scored.areas, norm_line)
    good = scored.good
    r_chains = []
    for n in chains:
        row = [0.0] * n_pk
        for c in cells[n]:
            row[c[0]] = c[1] * good[c[0]]
        r_chains.append(row)
    total = norm_claims(r_chains, scored.areas, inv_var, [need[n] for n in chains])
    areas = [
        (0.0 if o <= AREA_AGREEMENT * t else o - t) if t > 0 else o
        for o, t in zip(scored.areas, total, strict=True)
    ]
    accepted = []
    for n in chains:
        use = [m for m in matched_on[n] if good[m[1]]]
        if conf[n] >= min_confidence and use:
            accepted.append((n, conf[n], use))
    return BackgroundClaims(chains, accepted, areas, norm_line)


def norm_explained(
    matches: Matches, table: LineTable, norm_peak: list[bool], margin_keV: list[float]
) -> dict[int, bool]:
    """Per matched line of a non-NORM nuclide: whether the background explains its peak at
    least as well, so that the peak alone is no evidence for a threat.

    Either a strong NORM line matches the peak, or a NORM line sits nearer the peak's
    centroid than the source's line by more than ``margin_keV`` (per peak: the centroid's
    uncertainty times ``CENTROID_UNC_FACTOR`` plus the calibration error): the centroid
    itself then prefers the background line, and the background always holds the U and
    Th chains, even where they are too weak to be reported (Cr-51's 320.1 keV line
    13.8 keV below a 6σ NaI peak at 333.9 ± 2.2 keV, Ac-228's 338.4 keV 4.5 keV above
    it). A source line is never farther from the centroid than a NORM line by more than
    their spacing, so a NORM line within the margin of a source line (Ac-228's 835.7 keV by
    Mn-54's 834.8 keV) never explains its peak, and a farther one only where the centroid
    sits beyond the margin off the source's own line."""
    dist, is_norm = matches.distance_keV.tolist(), table.is_norm
    norm_offset_keV: dict[int, float] = {}  # per peak: its nearest matched NORM line
    for n, pairs in matches.matched_on.items():
        if is_norm[n]:
            for li, p in pairs:
                norm_offset_keV[p] = min(norm_offset_keV.get(p, math.inf), dist[li])
    return {
        li: norm_peak[p] or dist[li] - norm_offset_keV.get(p, math.inf) > margin_keV[p]
        for n, pairs in matches.matched_on.items()
        if not is_norm[n]
        for li, p in pairs
    }


def chains_present(
    cells: dict[int, list[list[float]]],
    strong_peaks: dict[int, set[int]],
    weight: list[float],
    need: list[float],
    conf: list[float],
    min_confidence: float,
) -> list[int]:
    """The NORM chains that take part in the joint fit: those that account for enough peaks
    (``weight``: the ranking weight, > ``need``), and enough of them through their strong
    lines (``strong_peaks``: one weak Ac-228 line on a Mn-54 peak is no Th-232 chain). A
    chain below half the reporting threshold that shares no peak with another chain cannot
    gain from the joint fit (its peaks stay as they are): out before fitting."""
    chains = [n for n, got in strong_peaks.items() if weight[n] >= need[n] and len(got) >= need[n]]
    floor = CANDIDATE_SHARE * min_confidence
    if len(chains) > 1:
        on = [{c[0] for c in cells[n] if c[1] > 0} for n in chains]
        shared = {p for k, on_k in enumerate(on) for p in on_k if any(p in o for o in on[k + 1 :])}
        return [
            n
            for n, on_n in zip(chains, on, strict=True)
            if conf[n] >= floor or not shared.isdisjoint(on_n)
        ]
    return [n for n in chains if conf[n] >= floor]


def norm_claims(
    r: list[list[float]], obs: list[float], inv_var: list[float], need: list[float]
) -> list[float]:
    """Area the NORM chains together predict on each peak, their activities fitted jointly.

    ``r`` is (chains, peaks): each chain's response on each peak through its matched lines;
    ``need`` per chain the peaks it must account for.
    Non-negative weighted least squares of the observed areas on all chains at once
    (a handful of unknowns), made robust to sources on NORM lines: nothing takes area away
    from a peak, so a fit that predicts over ``NORM_OVERPREDICTION`` × what a peak holds
    (and ``NORM_OVERPREDICTION_SIGMA`` more) was pulled up by a source on another peak; the
    peak with the largest excess over the prediction leaves the fit and it is repeated
    (I-131's 364 keV on Pb-214 352 must not make a U chain that claims I-131's 284/637 keV
    as Pb-214 295 / Bi-214 609). Peaks holding more than ``AREA_AGREEMENT`` × what the
    chains predict carry a source as well and leave the fit too. A chain that then accounts
    for fewer peaks (within that window) than it needs is dropped, as in the individual
    test that admitted it.
    """
    k_n = len(r)
    n_obs = len(obs)
    cols = [i for i, col in enumerate(zip(*r, strict=True)) if any(col)]
    if not cols:
        return [0.0] * n_obs
    rows = [[row[i] for i in cols] for row in r]
    o = [obs[i] for i in cols]
    iv = [inv_var[i] for i in cols]
    sig = [1.0 / math.sqrt(v) for v in iv]
    m = len(o)
    chains = range(k_n)
    # The normal equations over the peaks in use, summed peak by peak; a zero term (a chain
    # without response on a peak) adds exactly 0 and is left out.
    support = [[(j, v) for j, v in enumerate(row) if v] for row in rows]
    use, keep = [True] * m, [True] * k_n
    total = [0.0] * m
    for _ in range(m + k_n + 1):  # each pass drops a peak or a chain, or ends
        live = [k for k in chains if keep[k]]
        ata, atb = _normal_equations(live, support, rows, iv, o, use)
        # Predictions of the live chains (a dropped one predicts exactly 0 everywhere).
        total = [0.0] * m
        pred: dict[int, list[tuple[int, float]]] = {}
        for k, a_k in zip(live, nnls_small(ata, atb), strict=True):
            pred_k = pred[k] = []
            for j, v in support[k]:
                p = a_k * v
                pred_k.append((j, p))
                total[j] += p
        fitted = [i for i in range(m) if use[i] and total[i] > 0]
        if any(
            total[i] > NORM_OVERPREDICTION * o[i] + NORM_OVERPREDICTION_SIGMA * sig[i]
            for i in fitted
        ):
            use[max(fitted, key=lambda i: (o[i] - total[i]) / sig[i])] = False
            continue
        hot = [i for i in fitted if o[i] > AREA_AGREEMENT * total[i]]
        ok = [
            t > 0 and oi <= AREA_AGREEMENT * t and t <= AREA_AGREEMENT * oi
            for oi, t in zip(o, total, strict=True)
        ]
        short = [k for k in live if sum(1 for j, p in pred[k] if ok[j] and p > 0) < need[k]]
        if not hot and not short:
            break
        for i in hot:
            use[i] = False
        for k in short:
            keep[k] = False
    out = [0.0] * n_obs
    for j, c in enumerate(cols):
        out[c] = total[j]
    return out


def _normal_equations(
    live: list[int],
    support: list[list[tuple[int, float]]],
    rows: list[list[float]],
    iv: list[float],
    o: list[float],
    use: list[bool],
) -> tuple[list[list[float]], list[float]]:
    """AᵀWA and AᵀWb of the live chains over the peaks in use, summed peak by peak (plain
    loops: a few chains and peaks, where comprehension frames would dominate)."""
    ata, atb = [], []
    for ka in live:
        w_a = [(j, v * iv[j]) for j, v in support[ka] if use[j]]
        ata_row = []
        for kb in live:
            row_b = rows[kb]
            s = 0
            for j, x in w_a:
                v = row_b[j]
                if v:
                    s += x * v
            ata_row.append(s)
        ata.append(ata_row)
        s = 0
        for j, x in w_a:
            s += x * o[j]
        atb.append(s)
    return ata, atb


def nnls_small(ata: list[list[float]], atb: list[float]) -> list[float]:
    """min ‖A·x − b‖² subject to x ≥ 0 from the normal equations, for a few unknowns.

    The optimum is the unconstrained optimum on some support with all coefficients
    positive, and there the objective is −b·x: the full support when its solution is
    positive, else every smaller support (2^k − 2 for k unknowns, k ≤ 4 or so here),
    keeping the feasible one with the largest b·x.
    """
    k = len(atb)
    x_all = solve_small(ata, atb) if k else []
    if x_all is not None and (not x_all or min(x_all) > 0.0):
        return x_all  # the usual case: every chain fitted with a positive activity
    best, best_x = 0.0, [0.0] * k
    for mask in range(1, (1 << k) - 1):
        idx = [i for i in range(k) if mask >> i & 1]
        x = solve_small([[ata[i][j] for j in idx] for i in idx], [atb[i] for i in idx])
        if x is None or min(x) <= 0.0:
            continue
        gain = sum(atb[i] * xi for i, xi in zip(idx, x, strict=True))
        if gain > best:
            best, best_x = gain, [0.0] * k
            for i, xi in zip(idx, x, strict=True):
                best_x[i] = xi
    return best_x


def solve_small(a: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve a·x = b for a few unknowns (Cramer's rule up to 3, else Gaussian elimination
    with partial pivoting); None when (nearly) singular."""
    n = len(b)
    if n == 1:
        return None if abs(a[0][0]) <= SINGULAR_REL * abs(a[0][0]) else [b[0] / a[0][0]]
    if n == 2:
        return _cramer2(a, b)
    if n == 3:
        return _cramer3(a, b)
    return _gauss(a, b)


def _cramer2(a: list[list[float]], b: list[float]) -> list[float] | None:
    (p, q), (r, t) = a
    scale = max(abs(p), abs(q), abs(r), abs(t))
    det = p * t - q * r
    if abs(det) <= SINGULAR_REL * scale * scale:
        return None
    return [(b[0] * t - q * b[1]) / det, (p * b[1] - r * b[0]) / det]


def _cramer3(a: list[list[float]], b: list[float]) -> list[float] | None:
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = a
    scale = max(abs(a0), abs(a1), abs(a2), abs(b0), abs(b1), abs(b2), abs(c0), abs(c1), abs(c2))
    m0, m1, m2 = b1 * c2 - b2 * c1, b0 * c2 - b2 * c0, b0 * c1 - b1 * c0
    det = a0 * m0 - a1 * m1 + a2 * m2
    if abs(det) <= SINGULAR_REL * scale**3:
        return None
    y0, y1, y2 = b
    x0 = (y0 * m0 - a1 * (y1 * c2 - b2 * y2) + a2 * (y1 * c1 - b1 * y2)) / det
    x1 = (a0 * (y1 * c2 - b2 * y2) - y0 * m1 + a2 * (b0 * y2 - y1 * c0)) / det
    x2 = (a0 * (b1 * y2 - y1 * c1) - a1 * (b0 * y2 - y1 * c0) + y0 * m2) / det
    return [x0, x1, x2]


def _gauss(a: list[list[float]], b: list[float]) -> list[float] | None:
    n = len(b)
    m = [[*row, bi] for row, bi in zip(a, b, strict=True)]
    scale = max((abs(v) for row in a for v in row), default=0.0)
    for c in range(n):
        p = max(range(c, n), key=lambda i: abs(m[i][c]))
        if abs(m[p][c]) <= SINGULAR_REL * scale:
            return None
        m[c], m[p] = m[p], m[c]
        for i in range(c + 1, n):
            f = m[i][c] / m[c][c]
            for j in range(c, n + 1):
                m[i][j] -= f * m[c][j]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        x[i] = (m[i][n] - sum(m[i][j] * x[j] for j in range(i + 1, n))) / m[i][i]
    return x
