"""An emulated Swift Piksi/Duro RTK receiver: SBP over a TCP server port, 20 Hz solutions.

Per epoch it sends what a Piksi sends, in its order: MSG_GPS_TIME, MSG_POS_LLH, MSG_BASELINE_NED,
MSG_VEL_NED, built with Swift's own `sbp` classes (so the bytes are the protocol's). The truth
comes from a callable (e.g. an `AutopilotEmulator`, whose antenna it is), the noise from the
RTK model (10 mm horizontal RMS, 15 mm vertical σ when fixed). Fault injection for tests:
`mode` ("rtk_fixed", "rtk_float", "spp", "none"), `inject(bytes)` raw bytes into the stream
(garbage), `corrupt_next` flips a payload byte of the next POS_LLH after its CRC is computed.
`start()`/`stop()` or `async with` (a `Component`).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

import numpy as np
from sbp.navigation import MsgBaselineNED, MsgGPSTime, MsgPosLLH, MsgVelNED

from shared.clock import Clock, SystemClock
from shared.geo import Datum
from shared.lifecycle import Component

MODES: dict[str, tuple[int, float, float]] = {
    "rtk_fixed": (4, 0.010, 0.015),
    "rtk_float": (3, 0.25, 0.40),
    "spp": (1, 1.5, 2.5),
    "none": (0, 0.0, 0.0),
}
GPS_EPOCH_UNIX_S = 315_964_800
GPS_UTC_LEAP_S = 18

Truth = Callable[[], tuple[tuple[float, float, float], tuple[float, float, float]]]
"""() → ((lat_deg, lon_deg, height_m), (vel_north, vel_east, vel_down) m/s)."""


def static_truth(lat: float, lon: float, height: float) -> Truth:
    return lambda: ((lat, lon, height), (0.0, 0.0, 0.0))


class SbpReceiverEmulator(Component):
    """A TCP server streaming SBP solutions to every connected client."""

    def __init__(
        self,
        truth: Truth,
        base: tuple[float, float, float],
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        clock: Clock | None = None,
        rate_hz: float = 20.0,
        seed: int = 0,
        sender: int = 0x1234,
    ) -> None:
        super().__init__()
        self.truth = truth
        self.base = Datum(*base)
        self.host, self.port = host, port
        self.clock = clock or SystemClock()
        self.rate_hz = rate_hz
        self.rng = np.random.default_rng(seed)
        self.sender = sender
        self.mode = "rtk_fixed"
        self.corrupt_next = False
        self._inject = bytearray()
        self._writers: set[asyncio.StreamWriter] = set()
        self._clients: set[asyncio.Task] = set()
        self._server: asyncio.Server | None = None
        self.epochs = 0
        self.client_resets = 0

    def inject(self, data: bytes) -> None:
        """Raw bytes to put into the stream before the next epoch (garbage, torn frames)."""
        self._inject.extend(data)

    def epoch_bytes(self, utc_ns: int) -> bytes:
        """The SBP bytes of one solution epoch at UTC `utc_ns` (pure given the RNG)."""
        gps_ns = utc_ns + GPS_UTC_LEAP_S * 1_000_000_000 - GPS_EPOCH_UNIX_S * 1_000_000_000
        wn, rem_ns = divmod(gps_ns, 604_800 * 1_000_000_000)
        tow_ms, residual = divmod(rem_ns, 1_000_000)
        if residual >= 500_000:
            tow_ms, residual = tow_ms + 1, residual - 1_000_000
        flags, h_rms, v_sigma = MODES[self.mode]
        (lat, lon, h), (vn, ve, vd) = self.truth()
        s = self.sender
        out = bytearray(
            MsgGPSTime(sender=s, wn=wn, tow=tow_ms, ns_residual=residual, flags=1).to_binary()
        )
        if flags:
            truth_enu = self.base.to_enu(lat, lon, h)
            sigma = np.array([h_rms / math.sqrt(2), h_rms / math.sqrt(2), v_sigma])
            noise = self.rng.normal(0.0, 1.0, 3) * sigma
            nlat, nlon, nh = self.base.from_enu(truth_enu + noise)
            pos = MsgPosLLH(
                sender=s,
                tow=tow_ms,
                lat=float(nlat),
                lon=float(nlon),
                height=float(nh),
                h_accuracy=round(h_rms * 1000),
                v_accuracy=round(v_sigma * 1000),
                n_sats=22,
                flags=flags,
            ).to_binary()
            if self.corrupt_next:
                self.corrupt_next = False
                pos = pos[:10] + bytes([pos[10] ^ 0xFF]) + pos[11:]
            out += pos
            e, n, u = (truth_enu + noise) * 1000.0
            out += MsgBaselineNED(
                sender=s,
                tow=tow_ms,
                n=round(n),
                e=round(e),
                d=round(-u),
                h_accuracy=10,
                v_accuracy=15,
                n_sats=22,
                flags=flags,
            ).to_binary()
            out += MsgVelNED(
                sender=s,
                tow=tow_ms,
                n=round(vn * 1000),
                e=round(ve * 1000),
                d=round(vd * 1000),
                h_accuracy=30,
                v_accuracy=50,
                n_sats=22,
                flags=1,
            ).to_binary()
        return bytes(out)

    # --- lifecycle (`Component`: start/stop, async with) --------------------------------------

    @property
    def component_name(self) -> str:
        return "sbp-receiver-emulator"

    async def open(self) -> None:
        self._server = await asyncio.start_server(self._client, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._run(), name="sbp-receiver-emulator")

    async def close(self) -> None:
        for w in list(self._writers):
            w.close()  # the client handlers see EOF and return (cancelling them trips asyncio)
        if self._clients:
            await asyncio.wait(list(self._clients), timeout=1.0)
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.add(writer)
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        try:
            while await reader.read(1024):  # a Piksi accepts settings writes; we ignore them
                pass
        except ConnectionError:
            self.client_resets += 1  # the client went away; the finally cleans up
        finally:
            self._writers.discard(writer)
            self._clients.discard(task)
            writer.close()

    async def _run(self) -> None:
        period_ns = round(1e9 / self.rate_hz)
        while True:
            now = self.clock.time_ns()
            epoch = now - now % period_ns
            data = bytes(self._inject) + self.epoch_bytes(epoch)
            self._inject.clear()
            for w in list(self._writers):
                w.write(data)
            self.epochs += 1
            await asyncio.sleep((epoch + period_ns - self.clock.time_ns()) / 1e9)
