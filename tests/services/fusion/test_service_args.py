"""Command-line checks of `radswarm fusion` and `radswarm agent`: bad flags name themselves."""

from __future__ import annotations

import pytest

from services.cli import main


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fusion", "--uas", "u1", "--nav", "udpin:nohost"], "connection 'udpin:nohost'"),
        (
            ["fusion", "--uas", "u1", "--nav", "udpin:127.0.0.1:1", "--max-gap-s", "0"],
            "argument --max-gap-s",
        ),
        (["fusion", "--uas", "u/1", "--nav", "udpin:127.0.0.1:1"], "--uas"),
        (["agent", "--uas", "u1", "--autopilot", "sbp+tcp:127.0.0.1:1"], "speaks MAVLink"),
        (["agent", "--uas", "u1"], "--autopilot"),
    ],
)
def test_bad_flags_exit_2_naming_the_flag(argv, message, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_unusable_store_exits_2(tmp_path, capsys) -> None:
    bad = tmp_path / "not-a-db.sqlite"
    bad.write_bytes(b"this is not sqlite" * 100)
    code = main(["fusion", "--uas", "u1", "--nav", "udpin:127.0.0.1:0", "--store", str(bad)])
    assert code == 2
    assert "not-a-db.sqlite" in capsys.readouterr().err
