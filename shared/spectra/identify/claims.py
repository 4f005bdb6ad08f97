"""Claims: accepted hypotheses take the area they predict, in rank order.

An accepted nuclide claims the area it predicts from each peak it uses (the whole peak when
within ``AREA_AGREEMENT``), so background alone leaves no area for a threat nuclide while a
real source on top of background still does. Claims only take area away, so a hypothesis
already below the threshold stays there; each score depends on its own nuclide and the
residual areas alone, so a nuclide is rescored only when it is reached and a peak it uses
lost area since it was last scored.
"""

from __future__ import annotations

from collections.abc import Callable

from shared.spectra.identify.rules import (
    AREA_AGREEMENT,
    HOLDS_AREA_SIGMA,
    NORM_ONLY_FACTOR,
    RESCORE_SIGMA,
    STRONG_SIGMA,
    WITHIN_CHAIN_RATIO,
)

__all__ = ["Residual", "claim", "superset_first"]


class Residual:
    """Residual peak areas and what the scoring derives from them: per peak whether it is
    still usable (available and ≥ ``HOLDS_AREA_SIGMA`` σ) and area / σ²."""

    __slots__ = ("areas", "good", "rw")

    def __init__(
        self, areas: list[float], avail: list[bool], unc: list[float], inv_var: list[float]
    ) -> None:
        self.areas = areas
        self.good = [
            av and x >= HOLDS_AREA_SIGMA * u for av, x, u in zip(avail, areas, unc, strict=True)
        ]
        self.rw = [x * w for x, w in zip(areas, inv_var, strict=True)]


Score = Callable[[int, Residual], tuple[float, float]]  # nuclide → (confidence, activity)


def superset_first(
    order: list[int],
    peaks_of: dict[int, set[int]],
    conf: list[float],
    significance: list[float],
    min_confidence: float,
) -> list[int]:
    """``order`` with each reportable hypothesis moved ahead of those whose peaks it all
    accounts for, and a strong one more (≥ ``STRONG_SIGMA``): U-235 (143.8 and 185.7 keV)
    before Tc-99m on the 143.8 keV peak alone, Ba-133 (81, 303, 356 keV) before Xe-133
    (81 keV), Co-58 (811 and 511 keV) before Sr-85 (514 keV). The ranking weighs the peaks
    explained too, but a single line sitting a little closer could still win and then take
    the peak the larger hypothesis needs. A weak extra peak is no such reason (Eu-152 on
    Co-57's 122 keV and a 4σ Pb-214 352 keV peak of a background too weak to be claimed).
    ``peaks_of``: the peaks each hypothesis accounts for that still hold area."""
    out = list(order)
    for n in order:
        if conf[n] < min_confidence or not peaks_of[n]:
            continue
        pos = out.index(n)
        ahead = [
            k
            for k, m in enumerate(out[:pos])
            if peaks_of[m]
            and peaks_of[m] < peaks_of[n]
            and max(significance[i] for i in peaks_of[n] - peaks_of[m]) >= STRONG_SIGMA
        ]
        if ahead:
            out.insert(ahead[0], out.pop(pos))
    return out


def claim(
    order: list[int],
    first: dict[int, tuple[float, float]],
    scored: Residual,
    areas: list[float],
    score: Score,
    matched_on: dict[int, list[tuple[int, int]]],
    response: list[float],
    is_norm: list[bool],
    norm_line: dict[int, bool],
    avail: list[bool],
    unc: list[float],
    inv_var: list[float],
    min_confidence: float,
    within: list[int],
) -> list[tuple[int, float, list[tuple[int, int]]]]:
    """The accepted hypotheses of ``order`` as (nuclide, confidence, the (line, peak) pairs
    it uses), in claim order.

    ``first``: each nuclide's (confidence, activity) at the residual ``scored``; ``areas``:
    the residual areas now (after the background's claims); ``score`` rescores one nuclide;
    per line its ``response``; per nuclide ``is_norm``; per matched line of a source
    ``norm_line`` (the background explains its peak as well: ``norm.norm_explained``);
    per peak ``avail``, ``unc`` (floored area uncertainty), ``inv_var``;
    per nuclide ``within``: the ambient chain that holds it, else -1.
    """
    at_scored = dict(first)  # (confidence, activity) per nuclide scored at ``scored``
    accepted = []
    for n in order:
        c_n, a_n = _score_at(at_scored, n, score, scored)
        if c_n < min_confidence:
            continue
        use = [m for m in matched_on.get(n, ()) if scored.good[m[1]]]
        # Rescore only when a peak this nuclide uses lost area since the last scoring, and
        # more than ``RESCORE_SIGMA`` of its uncertainty.
        if areas is not scored.areas and any(
            scored.areas[p] - areas[p] > RESCORE_SIGMA * unc[p] for _, p in use
        ):
            scored = Residual(areas, avail, unc, inv_var)
            at_scored = {}
            c_n, a_n = _score_at(at_scored, n, score, scored)
            use = [m for m in matched_on.get(n, ()) if scored.good[m[1]]]
        if not is_norm[n] and use and all(norm_line[li] for li, _ in use):
            c_n *= NORM_ONLY_FACTOR
        if c_n < min_confidence:
            continue
        # A nuclide inside an ambient chain (Th-228 in Th-232) is that chain's lines alone:
        # only a chain clearly contradicted (its other lines missing where it predicts them)
        # leaves it as the answer, not a background whose chain merely scores a bit lower.
        m = within[n]
        if m >= 0 and first.get(m, (0.0, 0.0))[0] >= WITHIN_CHAIN_RATIO * first[n][0]:
            continue
        # Claim the peaks: a peak whose area agrees with a·r (within the window the crude
        # efficiency allows) is fully explained; a larger one keeps the excess.
        r_p: dict[int, float] = {}
        for li, p in use:
            r_p[p] = r_p.get(p, 0.0) + response[li]
        areas = list(areas)
        for i, r_i in r_p.items():
            pred = a_n * r_i
            claimed = r_i > 0 and areas[i] <= AREA_AGREEMENT * pred
            areas[i] = 0.0 if claimed else max(areas[i] - pred, 0.0)
        accepted.append((n, c_n, use))
    return accepted


def _score_at(
    cache: dict[int, tuple[float, float]], n: int, score: Score, scored: Residual
) -> tuple[float, float]:
    """Nuclide ``n``'s (confidence, activity) at ``scored``, scored once."""
    got = cache.get(n)
    if got is None:
        got = cache[n] = score(n, scored)
    return got
