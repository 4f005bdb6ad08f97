"""Where from the gross counts, what from the spectrum: a nuclide source's position from the
gross channel when that gross source is unambiguously the same source. Pure.

Why: a photopeak channel holds a fraction of the counts (the net of a ± 1.5 FWHM window: about
a sixth of Cs-137's gross counts with the GR1) and carries the side-window continuum's noise,
so its positions are several times less certain than the gross channel's — on a contour around
three Cs-137 sources, 0.3–1.2 m off with 1–2.5 m ellipses against 0.1–0.3 m with 0.5–1 m from
the gross counts. The gross channel cannot say *what* a source is; the nuclide channel can. So
a reported nuclide source takes the position, ellipse and strength of the gross source it
matches when

* they are each other's nearest (one-to-one, nearest pairs first), within `MATCH_M` or within
  the nuclide source's 95 % semi-major axis, whichever is larger, and
* no source of another nuclide lies within `BLEND_M` of the gross source (two nuclides that
  close are one blob in the gross counts: each keeps its own channel's estimate).

Such an entry keeps `channel` and `nuclide` (what it is) and `channel_strength_cps_at_1m` (the
photopeak channel's own), says `position_channel: "gross"`, and its activity and dose follow
from the gross strength. Every other entry says `position_channel` = its own channel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

GROSS = "gross"
MATCH_M = 2.0
BLEND_M = 3.0
ADOPTED = ("east_m", "north_m", "strength_cps_at_1m", "ellipse_95", "strength_unc",
           "significance", "open", "flags")  # fmt: skip


def _distance_m(a: dict[str, Any], b: dict[str, Any]) -> float:
    return math.hypot(a["east_m"] - b["east_m"], a["north_m"] - b["north_m"])


def _reach_m(entry: dict[str, Any]) -> float:
    major = entry["ellipse_95"]["major_m"]
    return max(MATCH_M, major if major is not None else 0.0)


def adopt_gross_positions(
    nuclide_entries: Sequence[dict[str, Any]],
    gross_entries: Sequence[dict[str, Any]],
    gross_mbq_per_cps: dict[str, float | None],
    dose_per_mbq: dict[str, float | None],
) -> list[dict[str, Any]]:
    """The nuclide entries, each with the matching gross source's position where unambiguous.

    `gross_mbq_per_cps[channel]`: MBq per gross cps at 1 m of that channel's nuclide (None:
    unknown detector response); `dose_per_mbq[channel]`: µSv/h at 1 m per MBq.
    """
    pairs = sorted(
        (_distance_m(n, g), i, j)
        for i, n in enumerate(nuclide_entries)
        for j, g in enumerate(gross_entries)
    )
    matched: dict[int, int] = {}
    taken: set[int] = set()
    for d, i, j in pairs:
        if i in matched or j in taken or d > _reach_m(nuclide_entries[i]):
            continue
        matched[i] = j
        taken.add(j)
    out = []
    for i, entry in enumerate(nuclide_entries):
        j = matched.get(i)
        if j is None or _blended(entry, gross_entries[j], nuclide_entries):
            out.append({**entry, "position_channel": entry["channel"]})
            continue
        gross = gross_entries[j]
        adopted = {**entry, **{k: gross[k] for k in ADOPTED}, "position_channel": GROSS}
        per = gross_mbq_per_cps.get(entry["channel"])
        if per is not None:
            adopted["activity_MBq"] = gross["strength_cps_at_1m"] * per
            dose = dose_per_mbq.get(entry["channel"])
            adopted["dose_uSv_h_at_1m"] = None if dose is None else adopted["activity_MBq"] * dose
        out.append(adopted)
    return out


def _blended(
    entry: dict[str, Any], gross: dict[str, Any], everyone: Sequence[dict[str, Any]]
) -> bool:
    """Another nuclide's source this close to the gross source: the gross counts mix them."""
    return any(
        other["channel"] != entry["channel"] and _distance_m(other, gross) < BLEND_M
        for other in everyone
    )
