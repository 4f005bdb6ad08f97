"""The emulated eMorpho's register file and list-mode engine; transport-free.

`EmulatedEmorpho.handle(request, now_ns)` answers one decoded request with the
reply bytes; the pty front end (`pty_device.py`) only moves bytes. Time comes in
as an argument, so tests can drive the device with a fake clock.

Behaviour (Bridgeport register model; details marked assumed in docs/clyc.md):
- fpga_action AR2 bit lm_run starts/stops list mode; AR0 clear_list_mode drops
  queued buffers, clear_statistics zeroes the counters.
- Accepted events fill 340-event buffers. A buffer closes when full, when its
  first event is older than `max_buffer_age_ns` (assumed, so slow rates still
  deliver data), or when list mode stops. Closed buffers wait in a FIFO of
  `fifo_buffers` (overflow drops the oldest and counts it); RR2 bit lm_done is
  set while the FIFO is not empty; reading MA_LISTMODE pops one buffer (a read
  with the FIFO empty returns an empty buffer: count 0).
- fpga_statistics: real time and dead time in units of 65536 ADC clocks, events
  and triggers, as uint32 registers low word first.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque
from collections.abc import Sequence

import numpy as np

from services.sim.emulators.emorpho.capture import ListModePacker
from services.sim.emulators.emorpho.model import ClycModel, EventSource
from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.listmode import BUFFER_BYTES, encode_buffer
from shared.devices.emorpho.timeline import CLOCK_NS, ROLLOVER_CLOCKS

_EMPTY_BUFFER = encode_buffer(np.empty(0), np.empty(0), np.empty(0))
_WRITABLE = {p.Address.MA_CONTROLS, p.Address.MA_ACTIONS}


class EmulatedEmorpho:
    """Register file + list-mode engine of one emulated eMorpho with a CLYC crystal."""

    def __init__(
        self,
        model: ClycModel | None = None,
        *,
        serial: str = "EMU-CLYC-0001",
        seed: int = 0,
        report_gain: bool = True,
        max_buffer_age_ns: int = 200_000_000,
        fifo_buffers: int = 256,
        min_advance_ns: int = 0,
    ) -> None:
        self.model = model or ClycModel()
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._gamma_cps = 0.0
        self._neutron_cps = 0.0
        self._line_weights: tuple[float, ...] | None = None
        self.max_buffer_age_ns = int(max_buffer_age_ns)
        if min_advance_ns < 0:
            raise ValueError(f"min_advance_ns must be >= 0, got {min_advance_ns}")
        self.min_advance_ns = int(min_advance_ns)
        """Generate events in steps of at least this much device time (0: at every call).

        Why: the driver polls the status register every 10 ms and each generation step has a
        fixed numpy cost of ~0.2 ms whatever the number of events; the world sets 50 ms. The
        Poisson process is memoryless, so coarser steps change no statistics — only how
        stale the FIFO and the statistics registers may be (by less than one step)."""
        self._fifo: deque[bytes] = deque(maxlen=fifo_buffers)
        self.lost_buffers = 0
        self.errors = 0
        self._packer = ListModePacker()
        self._pending_since_ns: float | None = None
        self._source: EventSource | None = None
        self._t0_ns = 0
        self._events = 0
        self._run_ns = 0
        """Running time accumulated since the last clear_statistics (ns)."""
        self._run_start_ns = 0
        self._stat_events = 0
        self.blocks: dict[p.Address, list[int]] = {
            a: [0] * n for a, n in p.BLOCK_WORDS.items() if a is not p.Address.MA_LISTMODE
        }
        ctrl = self.blocks[p.Address.MA_CONTROLS]
        ctrl[p.CR_FINE_GAIN] = 32768
        ctrl[p.CR_INTEGRATION_TIME] = self.model.dead_time_ns // CLOCK_NS
        res = self.blocks[p.Address.MA_RESULTS]
        res[p.RR_TEMPERATURE] = 25 * 16
        res[p.RR_ADC_SR] = 1000 // CLOCK_NS
        res[p.RR_VERSION] = (12 << 8) | 3
        res[p.RR_BUILD] = 1
        info = self.blocks[p.Address.MA_INFO]
        info[: p.INFO_SERIAL_WORDS] = p.serial_to_words(serial)
        if report_gain:
            micro = round(self.model.kev_per_bin * 1e6)
            info[p.INFO_GAIN_WORD : p.INFO_GAIN_WORD + 2] = p.u32_to_words([micro])

    # -- simulator hooks -------------------------------------------------------------
    def set_rates(
        self,
        gamma_cps: float,
        neutron_cps: float,
        line_weights: Sequence[float] | None = None,
    ) -> None:
        """Set the incident rates (and, optionally, the intensities of the model's gamma lines);
        takes effect from the next time the device advances."""
        if gamma_cps < 0 or neutron_cps < 0:
            raise ValueError(f"rates must be >= 0, got {gamma_cps}, {neutron_cps}")
        weights = None if line_weights is None else self.model.check_line_weights(line_weights)
        with self._lock:
            self._gamma_cps = float(gamma_cps)
            self._neutron_cps = float(neutron_cps)
            self._line_weights = weights

    def inject_buffer(self, raw: bytes) -> None:
        """Fault injection: queue 2048 raw bytes as the next list-mode buffer, whatever they say
        (a corrupt tail word, impossible events), behind the buffers already waiting."""
        if len(raw) != BUFFER_BYTES:
            raise ValueError(f"a list-mode buffer is {BUFFER_BYTES} bytes, got {len(raw)}")
        with self._lock:
            self._push(bytes(raw))

    @property
    def lm_running(self) -> bool:
        return bool(self.blocks[p.Address.MA_ACTIONS][2] & p.AR2_LM_RUN)

    # -- acquisition -----------------------------------------------------------------
    def advance(self, now_ns: int) -> None:
        """Generate the events up to `now_ns` and close buffers that are due."""
        with self._lock:
            self._advance(now_ns)

    def _advance(self, now_ns: int, *, force: bool = False) -> None:
        if self._source is None:
            return
        t_rel = float(now_ns - self._t0_ns)
        due = t_rel - self._source.t_now_ns >= self.min_advance_ns
        if t_rel > self._source.t_now_ns and (due or force):
            ev = self._source.advance(t_rel, self._gamma_cps, self._neutron_cps, self._line_weights)
            if len(ev):
                if self._pending_since_ns is None:
                    self._pending_since_ns = float(ev.t_ns[0])
                self._events += len(ev)
                full = self._packer.add(ev.energy, ev.short_sum, ev.time_raw)
                for i in range(0, len(full), BUFFER_BYTES):
                    self._push(full[i : i + BUFFER_BYTES])
                if len(full):
                    left = self._packer.pending
                    self._pending_since_ns = float(ev.t_ns[-left]) if left else None
        if (
            self._pending_since_ns is not None
            and t_rel - self._pending_since_ns >= self.max_buffer_age_ns
        ):
            self._close_partial()

    def _close_partial(self) -> None:
        buf = self._packer.flush()
        if buf:
            self._push(buf)
        self._pending_since_ns = None

    def _push(self, buf: bytes) -> None:
        if len(self._fifo) == self._fifo.maxlen:
            self.lost_buffers += 1
        self._fifo.append(buf)

    def _start(self, now_ns: int) -> None:
        self._t0_ns = now_ns
        self._run_start_ns = now_ns
        tau = self.dead_time_ns()
        if tau != self.model.dead_time_ns:
            self.model = dataclasses.replace(self.model, dead_time_ns=tau)
        self._source = EventSource(self.model, self._rng)

    def _stop(self, now_ns: int) -> None:
        self._advance(now_ns, force=True)
        self._close_partial()
        self._run_ns += now_ns - self._run_start_ns
        self._source = None

    def _statistics(self, now_ns: int) -> list[int]:
        clocks_per_unit = ROLLOVER_CLOCKS * CLOCK_NS  # ns per 65536 clocks
        running_ns = self._run_ns + (now_ns - self._run_start_ns if self._source else 0)
        real = running_ns // clocks_per_unit
        events = self._events - self._stat_events
        dead = events * self.model.dead_time_ns // clocks_per_unit
        regs = [real, events, events, dead] + [0] * 12
        return list(p.u32_to_words(regs))

    # -- protocol --------------------------------------------------------------------
    def handle(self, req: p.Request, now_ns: int) -> bytes:
        """Answer one request at time `now_ns` with the reply frame bytes."""
        exact = req.cmd is not p.CmdType.FPGA_READ or req.address == p.Address.MA_STATISTICS
        with self._lock:  # writes (start, stop, clear) and statistics see every event to now
            self._advance(now_ns, force=exact)
            return self._handle(req, now_ns)

    def _reply(self, req: p.Request, status: p.Status, words: bytes | tuple = ()) -> bytes:
        if status is not p.Status.OK:
            self.errors += 1
        return p.encode_reply(req.cmd, req.address, status, words)

    def _handle(self, req: p.Request, now_ns: int) -> bytes:
        try:
            addr = p.Address(req.address)
        except ValueError:
            return self._reply(req, p.Status.BAD_ADDRESS)
        if addr is p.Address.MA_LISTMODE:
            if req.cmd is not p.CmdType.FPGA_READ:
                return self._reply(req, p.Status.READ_ONLY)
            if req.offset != 0 or req.count != BUFFER_BYTES // 2:
                return self._reply(req, p.Status.BAD_RANGE)
            return self._reply(
                req, p.Status.OK, self._fifo.popleft() if self._fifo else _EMPTY_BUFFER
            )
        if addr not in self.blocks:
            return self._reply(req, p.Status.BAD_ADDRESS)
        block = self.blocks[addr]
        if addr is p.Address.MA_STATISTICS:
            block[:] = self._statistics(now_ns)
        if addr is p.Address.MA_RESULTS:
            status = block[p.RR_STATUS] & ~p.RR2_LM_DONE
            block[p.RR_STATUS] = status | (p.RR2_LM_DONE if self._fifo else 0)
        if req.offset + req.count > len(block):
            return self._reply(req, p.Status.BAD_RANGE)
        if req.cmd is p.CmdType.FPGA_READ:
            return self._reply(req, p.Status.OK, tuple(block[req.offset : req.offset + req.count]))
        if addr not in _WRITABLE:
            return self._reply(req, p.Status.READ_ONLY)
        was_running = self.lm_running
        block[req.offset : req.offset + req.count] = req.data
        if addr is p.Address.MA_ACTIONS:
            self._apply_actions(now_ns, was_running)
        return self._reply(req, p.Status.OK)

    def _apply_actions(self, now_ns: int, was_running: bool) -> None:
        actions = self.blocks[p.Address.MA_ACTIONS]
        if actions[0] & p.AR0_CLEAR_LIST_MODE:
            self._fifo.clear()
            self._packer.flush()
            self._pending_since_ns = None
        if actions[0] & p.AR0_CLEAR_STATISTICS:
            self._run_ns = 0
            self._run_start_ns = now_ns
            self._stat_events = self._events
        actions[0] = 0  # momentary commands
        running = self.lm_running
        if running and not was_running:
            self._start(now_ns)
        elif was_running and not running:
            self._stop(now_ns)

    def dead_time_ns(self) -> int:
        """Dead time per event the device applies: max(hold-off, integration) clocks."""
        ctrl = self.blocks[p.Address.MA_CONTROLS]
        return max(ctrl[p.CR_HOLD_OFF_TIME], ctrl[p.CR_INTEGRATION_TIME]) * CLOCK_NS
