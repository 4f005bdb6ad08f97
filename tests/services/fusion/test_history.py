"""Selector parameters of the fused-history queryable."""

from __future__ import annotations

import pytest

from services.cli import main
from services.fusion.history import (
    SEQ_MAX,
    HistoryParamError,
    HistoryRequest,
    capped_range,
    parse_history,
)
from services.fusion.service import default_store_path


def test_ranges_last_and_defaults() -> None:
    assert parse_history({"seq_lo": "100", "seq_hi": "200"}) == HistoryRequest(100, 200)
    assert parse_history({"seq_lo": "7"}) == HistoryRequest(7, SEQ_MAX)
    assert parse_history({}) == HistoryRequest(0, SEQ_MAX)
    assert parse_history({"last": ""}) == HistoryRequest(last=True)
    assert parse_history({"seq_lo": "1", "_time": "[..]"}) == HistoryRequest(1, SEQ_MAX)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"seq_lo": "-1"}, "seq_lo='-1': expected a non-negative integer"),
        ({"seq_hi": "x"}, "seq_hi='x'"),
        ({"seq_lo": str(2**63)}, "above the largest seq"),
        ({"seq_lo": "5", "seq_hi": "4"}, "seq_lo=5 is above seq_hi=4"),
        ({"from": "3"}, "unknown selector parameter 'from'"),
        ({"last": "", "seq_lo": "1"}, "cannot be combined"),
        ({"last": "3"}, "takes no value"),
    ],
)
def test_bad_parameters_name_what_is_wrong(params: dict, message: str) -> None:
    with pytest.raises(HistoryParamError, match=message):
        parse_history(params)


def test_capped_range() -> None:
    assert capped_range(HistoryRequest(last=True), None) is None
    assert capped_range(HistoryRequest(last=True), 41) == (41, 42)
    assert capped_range(HistoryRequest(50, 60), 41) is None
    assert capped_range(HistoryRequest(5, 5), 41) is None
    assert capped_range(HistoryRequest(5, 60), 41) == (5, 60)


def test_store_path_and_datum_argument() -> None:
    assert str(default_store_path("u1", {})) == "fused-u1.sqlite"
    assert str(default_store_path("u1", {"STATE_DIRECTORY": "/var/lib/rs:/x"})) == (
        "/var/lib/rs/fused-u1.sqlite"
    )


@pytest.mark.parametrize("bad", ["47.5,8.25", "91,0,0", "nan,0,0", "a,b,c", "0,181,0"])
def test_a_bad_datum_exits_2_naming_the_flag(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["fusion", "--uas", "u1", "--nav", "udpin:127.0.0.1:1", "--datum", bad])
    assert exit_info.value.code == 2
    assert "argument --datum" in capsys.readouterr().err
