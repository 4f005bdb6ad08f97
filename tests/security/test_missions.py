"""Missions: a watcher adopts only authentic missions, never one from the far future; services
refuse to start with an identity that cannot sign what they issue.

`MissionWatch` is fed directly (its runtime reduced to what it touches), with real keys.
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import pytest

from services.cli import main as cli
from shared.mesh.codec import encode
from shared.messages import Geofence, Mission
from shared.mission import MAX_FUTURE_NS, MissionWatch
from shared.signing import SigningKey, TrustStore, sign

from .conftest import FLEET, NOW


class _Runtime:
    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def subscribe(self, *_args: object, **_kwargs: object) -> None:
        return None

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


def mission(t_ns: int, mode: str = "seek") -> Mission:
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    return Mission(
        t_ns=t_ns, seq=0, fleet_id=FLEET, mission_id="m1", mode=mode, datum_lat_deg=47.0,
        datum_lon_deg=8.0, datum_alt_m=400.0, altitude_m=10.0, geofence=fence,
    )  # fmt: skip


def watch(trust: TrustStore | None) -> tuple[MissionWatch, _Runtime]:
    rt = _Runtime()
    return MissionWatch(rt, FLEET, trust), rt  # type: ignore[arg-type]


def test_a_secure_watcher_adopts_only_missions_a_ground_identity_signed(pki_dir: Path) -> None:
    trust = TrustStore.from_pki(pki_dir, now=NOW)
    gs = SigningKey.load(pki_dir, "ground", "gs", now=NOW)
    view = SigningKey.load(pki_dir, "view", "v1", now=NOW)
    brain = SigningKey.load(pki_dir, "brain", "b1", now=NOW)
    w, rt = watch(trust)
    real = sign(mission(time.time_ns()), gs)
    assert w._accept(real, encode(real))
    for forged in (
        mission(time.time_ns(), "abort"),
        sign(mission(time.time_ns(), "abort"), view),
        sign(mission(time.time_ns(), "abort"), brain),
    ):
        assert not w._accept(forged, encode(forged))
    assert w.mission == real
    assert rt.counters == {"mission_rejected_unsigned": 1, "mission_rejected_not_allowed": 2}


def test_a_mission_from_the_far_future_cannot_pin_the_fleet(pki_dir: Path) -> None:
    gs = SigningKey.load(pki_dir, "ground", "gs", now=NOW)
    for trust in (None, TrustStore.from_pki(pki_dir, now=NOW)):
        w, rt = watch(trust)
        now = time.time_ns()
        ahead = sign(mission(now + MAX_FUTURE_NS + 60 * 10**9, "abort"), gs)
        assert not w._accept(ahead, encode(ahead))
        assert rt.counters["mission_rejected_future"] == 1
        current = sign(mission(time.time_ns()), gs)
        assert w._accept(current, encode(current)) and w.mission == current


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["swarm", "--fleet", FLEET, "--id", "b1", "--identity", "ground-gs"], "brain-b1"),
        (["swarm", "--fleet", FLEET, "--id", "b2", "--identity", "brain-b1"], "brain-b2"),
        (["ground", "--fleet", FLEET, "--identity", "brain-b1"], "ground identity"),
        (["ground", "--fleet", FLEET, "--identity", "view-v1"], "ground identity"),
    ],
)
def test_an_issuer_refuses_an_identity_that_cannot_sign_for_it(
    pki_dir: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    monkeypatch.setenv("RADSWARM_PKI", str(pki_dir))  # restored after the test (the flags set it)
    monkeypatch.setenv("RADSWARM_IDENTITY", "")
    extra = ["--router", "tls/127.0.0.1:1", "--pki", str(pki_dir)]
    if argv[0] == "ground":
        from shared.mission import write_mission

        path = tmp_path / "mission.toml"
        write_mission(path, mission(time.time_ns()))
        extra += ["--mission", str(path), "--out", str(tmp_path / "out")]
    assert cli([*argv, *extra]) == 2
    assert message in capsys.readouterr().err
