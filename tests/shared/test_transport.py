"""Connection strings and the UDP link."""

from __future__ import annotations

import asyncio

import pytest

from shared.transport import ConnectionStringError, Endpoint, open_link, parse_connection


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("udpin:0.0.0.0:14550", Endpoint("mavlink", "udpin", host="0.0.0.0", port=14550)),
        ("udp:127.0.0.1:0", Endpoint("mavlink", "udpin", host="127.0.0.1", port=0)),
        ("udpout:10.0.0.2:14555", Endpoint("mavlink", "udpout", host="10.0.0.2", port=14555)),
        ("tcp:localhost:5760", Endpoint("mavlink", "tcp", host="localhost", port=5760)),
        ("/dev/ttyACM0,921600", Endpoint("mavlink", "serial", device="/dev/ttyACM0", baud=921600)),
        ("/dev/ttyS1", Endpoint("mavlink", "serial", device="/dev/ttyS1", baud=57600)),
        (
            "serial:/dev/ttyUSB0,115200",
            Endpoint("mavlink", "serial", device="/dev/ttyUSB0", baud=115200),
        ),
        ("sbp+tcp:192.168.0.222:55555", Endpoint("sbp", "tcp", host="192.168.0.222", port=55555)),
        ("sbp+serial:/dev/ttyUSB1", Endpoint("sbp", "serial", device="/dev/ttyUSB1", baud=115200)),
        ("sbp+udpin:0.0.0.0:55556", Endpoint("sbp", "udpin", host="0.0.0.0", port=55556)),
    ],
)
def test_connection_strings(text: str, expected: Endpoint) -> None:
    assert parse_connection(text) == expected
    assert parse_connection(str(expected)) == expected


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("udpin:14550", "HOST:PORT"),
        ("tcp:host:port", "not a number"),
        ("tcp:host:0", "out of range"),
        ("udpout:h:70000", "out of range"),
        ("/dev/ttyACM0,fast", "baud"),
        ("COM3", "use udpin"),
        ("sbp+", "use udpin"),
    ],
)
def test_bad_connection_strings_say_what_is_wrong(text: str, match: str) -> None:
    with pytest.raises(ConnectionStringError, match=match):
        parse_connection(text)


async def test_udpin_answers_the_last_sender_and_udpout_its_peer() -> None:
    server = await open_link("udpin:127.0.0.1:0")
    port = server.local_address[1]
    server.send(b"nobody")  # no peer yet: counted, not raised
    assert server.counters["tx_no_peer"] == 1
    client = await open_link(f"udpout:127.0.0.1:{port}")
    client.send(b"ping")
    assert await asyncio.wait_for(server.recv(), 2) == b"ping"
    server.send(b"pong")
    assert await asyncio.wait_for(client.recv(), 2) == b"pong"
    client.close()
    server.close()


async def test_serial_link_on_a_pty() -> None:
    import os

    master, slave = os.openpty()
    try:
        link = await open_link(f"{os.ttyname(slave)},115200")
        os.write(master, b"\xfe\x09hello")
        assert await asyncio.wait_for(link.recv(), 2) == b"\xfe\x09hello"
        link.send(b"to-device")
        assert os.read(master, 100) == b"to-device"
        link.close()
    finally:
        os.close(master)
        os.close(slave)


async def test_udp_receiver_gets_datagrams_without_the_queue() -> None:
    server = await open_link("udpin:127.0.0.1:0")
    got: list[bytes] = []
    server.set_receiver(got.append)
    client = await open_link(f"udpout:127.0.0.1:{server.local_address[1]}")
    client.send(b"one")
    client.send(b"two")
    for _ in range(100):
        if len(got) == 2:
            break
        await asyncio.sleep(0.01)
    assert got == [b"one", b"two"] and server.counters["rx_bytes"] == 6
    server.send(b"back")  # the sender is still the peer replies go to
    assert await asyncio.wait_for(client.recv(), 2) == b"back"
    client.close()
    server.close()
