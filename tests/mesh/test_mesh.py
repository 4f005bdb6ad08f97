"""The mesh foundation over a real Python router on loopback, with separate processes."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
import time

import msgspec
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared import keys
from shared.mesh.codec import encode
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import ALL_MESSAGES, Health, NavFix
from tests.mesh.conftest import REPO, spawn_peer, wait_for_line
from tests.strategies import messages

pytestmark = pytest.mark.mesh


def _runtime(endpoint: str, name: str = "tester") -> ServiceRuntime:
    session = zenoh.open(client_config(endpoint))
    return ServiceRuntime(ServiceIdentity(name, "test", "u0"), session, asyncio.get_running_loop())


@settings(max_examples=1, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_every_message_type_round_trips_across_processes(router: str, data: st.DataObject) -> None:
    """One process publishes every type through the router; this one decodes them equal."""
    sent = [data.draw(messages(t)) for t in ALL_MESSAGES for _ in range(2)]
    got: list[bytes] = []
    session = zenoh.open(client_config(router))
    subscriber = session.declare_subscriber("test/rt/*", lambda s: got.append(s.payload.to_bytes()))
    peer = spawn_peer("republish", router)
    try:
        wait_for_line(peer, "ready")
        assert peer.stdin is not None
        for message in sent:
            peer.stdin.write(encode(message).hex() + "\n")
        peer.stdin.close()
        wait_for_line(peer, "done")
        deadline = time.monotonic() + 5
        while len(got) < len(sent) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        peer.kill()
        peer.wait()
        subscriber.undeclare()
        session.close()
    decoded = [msgspec.msgpack.decode(p, type=type(m)) for p, m in zip(got, sent, strict=True)]
    assert decoded == sent


async def test_sigkilled_token_vanishes_fast_and_ls_forgets_it(router: str) -> None:
    key = keys.service_token("test", "u9", "victim")
    runtime = _runtime(router)
    try:
        watch = runtime.watch_liveliness("rs/test/**")
        peer = spawn_peer("token", router, key)
        await asyncio.to_thread(wait_for_line, peer, "ready")
        change = await watch.get(timeout_s=5)
        assert change.key == key and change.alive
        listed = await _ls(router)
        assert "svc     test/u9/victim" in listed
        peer.send_signal(signal.SIGKILL)
        killed = time.perf_counter()
        change = await watch.get(timeout_s=5)
        gone_s = time.perf_counter() - killed
        assert change.key == key and not change.alive
        assert gone_s < 0.1, f"token outlived SIGKILL by {gone_s * 1e3:.0f} ms"
        assert "svc     test/u9/victim" not in await _ls(router)
        peer.wait()
    finally:
        runtime.close()


async def _ls(router: str) -> str:
    result = await asyncio.to_thread(
        subprocess.run,
        [sys.executable, "-m", "services", "ls", "--router", router, "--timeout", "1"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


async def test_garbage_payload_is_counted_and_subscriber_goes_on(router: str) -> None:
    runtime = _runtime(router)
    sender = zenoh.open(client_config(router))
    try:
        subscription = runtime.subscribe("test/nav", NavFix)
        publisher = sender.declare_publisher("test/nav")
        await asyncio.sleep(0.3)
        fix = NavFix(
            t_ns=5, seq=1, uas_id="u1", lat_deg=36.1, lon_deg=-115.1, alt_m=600.0,
            east_m=1.0, north_m=2.0, up_m=3.0, fix="rtk_fixed", h_acc_m=0.01, v_acc_m=0.015,
        )  # fmt: skip
        publisher.put(b"\xc1 not msgpack")
        publisher.put(msgspec.msgpack.encode({"schema": "nav_fix", "seq": -3}))
        publisher.put(encode(fix))
        received = await subscription.get(timeout_s=5)
        assert received.message == fix and received.key == "test/nav"
        assert subscription.decode_errors == 2
        health = runtime.health_message(seq=0)
        assert health.counters["decode_errors"] == 2
        publisher.undeclare()
    finally:
        sender.close()
        runtime.close()


def test_sigterm_ends_a_service_within_2s_with_session_closed(router: str) -> None:
    watcher = zenoh.open(client_config(router))
    changes: list[tuple[str, bool]] = []
    subscriber = watcher.liveliness().declare_subscriber(
        "rs/test/**", lambda s: changes.append((str(s.key_expr), s.kind == zenoh.SampleKind.PUT))
    )
    health: list[Health] = []
    health_sub = watcher.declare_subscriber(
        keys.health("test", "u1"),
        lambda s: health.append(msgspec.msgpack.decode(s.payload.to_bytes(), type=Health)),
    )
    peer = spawn_peer("service", router, "test")
    try:
        wait_for_line(peer, "ready")
        deadline = time.monotonic() + 5
        while not health and time.monotonic() < deadline:
            time.sleep(0.05)
        assert health and health[0].service == "testsvc" and health[0].status == "ok"
        peer.send_signal(signal.SIGTERM)
        started = time.perf_counter()
        code = peer.wait(timeout=10)
        elapsed = time.perf_counter() - started
        assert code == 0, peer.stderr.read() if peer.stderr else ""
        assert elapsed < 2.0
        token = keys.service_token("test", "u1", "testsvc")
        time.sleep(0.2)
        assert (token, True) in changes and (token, False) in changes
    finally:
        if peer.poll() is None:
            peer.kill()
        subscriber.undeclare()
        health_sub.undeclare()
        watcher.close()


def test_sigterm_while_router_is_down_still_ends_promptly() -> None:
    peer = spawn_peer("service", "tcp/127.0.0.1:9", "test")
    try:
        time.sleep(1.0)
        assert peer.poll() is None, "service must wait for its router, not exit"
        peer.send_signal(signal.SIGTERM)
        assert peer.wait(timeout=2) == 0
    finally:
        if peer.poll() is None:
            peer.kill()


async def test_queryable_answers_and_survives_a_failing_handler(router: str) -> None:
    server = _runtime(router, "server")
    client = _runtime(router, "client")
    fix = NavFix(
        t_ns=5, seq=1, uas_id="u1", lat_deg=36.1, lon_deg=-115.1, alt_m=600.0,
        east_m=1.0, north_m=2.0, up_m=3.0, fix="rtk_fixed", h_acc_m=0.01, v_acc_m=0.015,
    )  # fmt: skip

    async def answer(query: zenoh.Query) -> None:
        if query.parameters.get("fail") is not None:
            raise ValueError("asked to fail")
        if query.parameters.get("many") is not None:  # like a history: many samples, one key
            for seq in range(5):
                query.reply(str(query.key_expr), encode(msgspec.structs.replace(fix, seq=seq)))
            return
        query.reply(str(query.key_expr), encode(fix))

    try:
        server.queryable("rs/test/uas/u1/nav/fix", answer)
        await asyncio.sleep(0.3)
        assert [r.message for r in await client.get("rs/test/uas/u1/nav/fix", NavFix)] == [fix]
        assert await client.get("rs/test/uas/u1/nav/fix?fail", NavFix) == []
        assert client.counters["query_error_replies"] == 1
        assert server.counters["query_errors"] == 1
        assert [r.message for r in await client.get("rs/test/uas/*/nav/fix", NavFix)] == [fix]
        many = await client.get("rs/test/uas/u1/nav/fix?many", NavFix)
        assert [r.message.seq for r in many] == [0, 1, 2, 3, 4], "every reply is kept"
    finally:
        client.close()
        server.close()


async def test_full_queue_drops_oldest_and_counts(router: str) -> None:
    receiver = _runtime(router, "slow")
    sender = zenoh.open(client_config(router))
    try:
        subscription = receiver.subscribe("test/burst", Health, maxsize=5)
        publisher = sender.declare_publisher("test/burst")
        await asyncio.sleep(0.3)
        for seq in range(20):
            publisher.put(
                encode(Health(t_ns=1, seq=seq, service="x", status="ok", uptime_s=0, loop_lag_ms=0))
            )
        deadline = time.monotonic() + 5
        while subscription.received < 20 and time.monotonic() < deadline:
            await asyncio.to_thread(time.sleep, 0.05)  # keep the loop from draining
        assert subscription.dropped == 15
        assert [(await subscription.get(1)).message.seq for _ in range(5)] == [15, 16, 17, 18, 19]
        publisher.undeclare()
    finally:
        sender.close()
        receiver.close()
