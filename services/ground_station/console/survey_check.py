"""A survey plan as the console receives it, checked field by field before it becomes a plan.

Why here and not only in the `Mission` struct: the struct refuses a bad survey with one
message for the whole mission, and it does not know that a lane end outside the geofence is
never reached (the agents clamp every slot into the fence, so such a survey would never end).
The operator needs to know which input to fix, so every refusal names its field
(`SurveyError.field`), using the same lane rules the brain and the fast simulator plan with.

Pure: the edited mission's fields in (JSON values, not yet typed), nothing out, or a refusal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from shared.swarm.survey import SurveyError, check_in_fence, plan_lanes

FENCE_FIELDS = ("min_east_m", "min_north_m", "max_east_m", "max_north_m")


def check_survey(data: Mapping[str, Any]) -> int:
    """The lane count of the survey `data` asks for; `SurveyError` naming the field if none."""
    area_min_m = _pair(data.get("area_min_m"), "area_min_m")
    area_max_m = _pair(data.get("area_max_m"), "area_max_m")
    spacing = data.get("line_spacing_m")
    if not _is_number(spacing):
        raise SurveyError(f"line_spacing_m must be a number of metres, got {spacing!r}",
                          "line_spacing_m")  # fmt: skip
    lanes = plan_lanes(area_min_m, area_max_m, float(spacing))
    fence = data.get("geofence")
    if isinstance(fence, Mapping) and all(_is_number(fence.get(f)) for f in FENCE_FIELDS):
        # a malformed fence is the struct's to refuse, with its own message
        check_in_fence(
            area_min_m, area_max_m,
            (float(fence["min_east_m"]), float(fence["min_north_m"])),
            (float(fence["max_east_m"]), float(fence["max_north_m"])),
        )  # fmt: skip
    return len(lanes)


def _pair(value: object, name: str) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(_is_number(v) and math.isfinite(v) for v in value)
    ):
        raise SurveyError(f"{name} must be [east, north] in metres, got {value!r}", name)
    return float(value[0]), float(value[1])


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
