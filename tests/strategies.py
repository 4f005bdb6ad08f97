"""Hypothesis strategies derived from the msgspec schema itself.

Built from `msgspec.inspect`, so a field added to a message is covered with its declared
constraints without editing the tests. Cross-field rules that live in `__post_init__`
(e.g. geofence min < max) are satisfied by small fix-ups after drawing.
"""

from __future__ import annotations

from typing import Any

import msgspec
import msgspec.inspect as mi
from hypothesis import strategies as st

from shared.messages import Message

_TEXT = st.characters(codec="utf-8", exclude_categories=("Cs",))


def _floats(info: mi.FloatType) -> st.SearchStrategy[float]:
    lo = info.ge if info.ge is not None else info.gt
    hi = info.le if info.le is not None else info.lt
    return st.floats(
        min_value=lo,
        max_value=hi,
        allow_nan=False,
        allow_infinity=False,
        exclude_min=info.gt is not None,
        exclude_max=info.lt is not None,
    )


def _ints(info: mi.IntType) -> st.SearchStrategy[int]:
    lo = info.ge if info.ge is not None else (info.gt + 1 if info.gt is not None else -(2**63))
    hi = info.le if info.le is not None else (info.lt - 1 if info.lt is not None else 2**63 - 1)
    return st.integers(min_value=lo, max_value=hi)


def _strings(info: mi.StrType) -> st.SearchStrategy[str]:
    if info.pattern is not None:
        return st.from_regex(info.pattern, fullmatch=True).filter(
            lambda s: len(s) <= (info.max_length or 10**6)
        )
    return st.text(_TEXT, min_size=info.min_length or 0, max_size=min(info.max_length or 32, 32))


def strategy_for(info: mi.Type) -> st.SearchStrategy[Any]:
    """A strategy of builtin values (dicts, lists, scalars) valid for a msgspec type."""
    if isinstance(info, mi.Metadata):
        # A rule checked in `__post_init__` (ids) is stated for tools in the JSON Schema only.
        pattern = (info.extra_json_schema or {}).get("pattern")
        if pattern is not None and isinstance(info.type, mi.StrType):
            return _strings(msgspec.structs.replace(info.type, pattern=pattern))
        return strategy_for(info.type)
    if isinstance(info, mi.FloatType):
        return _floats(info)
    if isinstance(info, mi.IntType):
        return _ints(info)
    if isinstance(info, mi.BoolType):
        return st.booleans()
    if isinstance(info, mi.StrType):
        return _strings(info)
    if isinstance(info, mi.BytesType):
        return st.binary(min_size=info.min_length or 0, max_size=min(info.max_length or 64, 64))
    if isinstance(info, mi.NoneType):
        return st.none()
    if isinstance(info, mi.LiteralType):
        return st.sampled_from(info.values)
    if isinstance(info, mi.ListType):
        return st.lists(strategy_for(info.item_type), max_size=min(info.max_length or 8, 8))
    if isinstance(info, mi.TupleType):
        return st.tuples(*(strategy_for(t) for t in info.item_types))
    if isinstance(info, mi.DictType):
        return st.dictionaries(
            strategy_for(info.key_type), strategy_for(info.value_type), max_size=4
        )
    if isinstance(info, mi.UnionType):
        return st.one_of([strategy_for(t) for t in info.types])
    if isinstance(info, mi.StructType):
        return _struct(info)
    raise NotImplementedError(f"no strategy for {info!r}")


def _struct(info: mi.StructType) -> st.SearchStrategy[dict[str, Any]]:
    fields = {f.name: strategy_for(f.type) for f in info.fields if f.name != "version"}
    base = st.fixed_dictionaries(fields)
    if info.tag is not None:
        base = base.map(lambda d: {info.tag_field: info.tag, **d})
    return base.map(lambda d: _fix_cross_field_rules(info.cls.__name__, d))


def _fix_cross_field_rules(name: str, value: dict[str, Any]) -> dict[str, Any]:
    if name == "Geofence":
        for axis in ("east", "north"):
            lo, hi = sorted((value[f"min_{axis}_m"], value[f"max_{axis}_m"]))
            value[f"min_{axis}_m"], value[f"max_{axis}_m"] = lo, hi + 1.0 if lo == hi else hi
    if name == "Mission":
        lo, hi = sorted((value["spin_min_radps"], value["spin_max_radps"]))
        value["spin_min_radps"], value["spin_max_radps"] = lo, hi
        if value["mode"] == "contour" and value["contour_cps"] <= 0.0:
            value["contour_cps"] = 1.0
        if value["mode"] == "survey":  # a valid area whatever was drawn
            (e0, n0), (e1, n1) = value["area_min_m"], value["area_max_m"]
            lo, hi = [min(e0, e1), min(n0, n1)], [max(e0, e1), max(n0, n1)]
            for k in (0, 1):
                if lo[k] == hi[k]:  # widen inwards from whichever bound has room
                    lo[k], hi[k] = (lo[k] - 1.0, hi[k]) if lo[k] > 0 else (lo[k], hi[k] + 1.0)
            value["area_min_m"], value["area_max_m"] = tuple(lo), tuple(hi)
            span = value["area_max_m"][1] - value["area_min_m"][1]
            value["line_spacing_m"] = max(value["line_spacing_m"], 0.1, span / 10_000)
        if value["mode"] == "refine":  # an orbit inside the fence whatever was drawn
            fence = value["geofence"]
            half_e = (fence["max_east_m"] - fence["min_east_m"]) / 2
            half_n = (fence["max_north_m"] - fence["min_north_m"]) / 2
            value["refine_east_m"] = fence["min_east_m"] + half_e
            value["refine_north_m"] = fence["min_north_m"] + half_n
            # half the room at most: the centre and its rounding stay well inside the fence
            room = min(half_e, half_n) / 2
            value["refine_radius_m"] = min(max(value["refine_radius_m"], 1e-3), room)
        recalled = {r["uas_id"]: r for r in value.get("recalled", [])}  # one recall per drone
        value["recalled"] = list(recalled.values())
        ceiling_m = value["geofence"].get("max_up_m", 120.0)
        value["altitude_m"] = min(value["altitude_m"], ceiling_m)
    return value


def messages(message_type: type[Message]) -> st.SearchStrategy[Message]:
    """Valid instances of a message type."""
    return _struct(mi.type_info(message_type)).map(
        lambda d: msgspec.convert(d, message_type, strict=False)
    )
