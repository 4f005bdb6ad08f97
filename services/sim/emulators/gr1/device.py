"""The emulated GR1's behaviour: settings, control reports, and event reports from a spectrum.

Pure: no sockets and no clock; `generate(dt_s)` is told how much device time passed. The
socket server (`server.py`) drives it in real time; tests drive it directly.

What the emulator does like the device: 63-byte event reports of up to 31 events each, events
below the LLD channel are not reported, a non-paralyzable dead time of 10 µs per event (so the
driver's live-time correction has something real to correct), the control reports of
`gr1_protocol` answered for any report type. What it does not: the gain and bias settings are
stored and read back but do not change the spectrum (their mapping to keV/channel and to charge
collection is not public); reports are not paced at the USB interrupt interval.
"""

from __future__ import annotations

import errno
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.sim.gamma_response import (
    Background,
    DetectorResponse,
    EventSampler,
    GammaLine,
    SpectrumBasis,
    gr1_czt,
)
from shared.devices.gr1 import protocol as proto

DEFAULT_BACKGROUND = Background()
CS137_KEV = 661.657
MAX_CACHED_BASES = 8


class ControlRefused(Exception):
    """A control request the device stalls (the server replies with `errno`)."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.errno = code


@dataclass
class DeviceCounters:
    """What the emulated device did; the world process and tests read these."""

    reports: int = 0
    events: int = 0
    lost_dead_time: int = 0
    below_lld: int = 0
    control_requests: int = 0
    control_refused: int = 0


def nonparalyzable_keep(times_s: np.ndarray, dead_time_s: float, last_s: float) -> np.ndarray:
    """Mask of events a non-paralyzable counter records: each recorded event blinds it for τ.

    `last_s` is the time of the last recorded event before this batch (−inf if none).
    """
    keep = np.ones(times_s.size, dtype=bool)
    if times_s.size == 0:
        return keep
    gaps = np.diff(times_s, prepend=last_s)
    if np.all(gaps >= dead_time_s):
        return keep
    last = last_s
    for i, t in enumerate(times_s):
        if t - last < dead_time_s:
            keep[i] = False
        else:
            last = t
    return keep


class GR1Device:
    """State and behaviour of one emulated GR1 / GR1-A."""

    def __init__(
        self,
        serial: str,
        *,
        product_id: int = proto.PRODUCT_GR1A,
        firmware_bcd: int = 0x0102,
        detector: DetectorResponse | None = None,
        seed: int = 0,
        gain: int = 0,
        bias: int = 0,
        lld_channel: int = proto.DEFAULT_LLD_CHANNEL,
        dead_time_s: float = proto.DEAD_TIME_PER_EVENT_S,
    ) -> None:
        proto.encode_control(proto.Report.GET_SERIAL, serial)  # validates the serial
        if product_id not in proto.MODELS:
            raise ValueError(f"product id 0x{product_id:04X} is not a GR1 model")
        self.serial = serial
        self.vendor_id = proto.VENDOR_ID
        self.product_id = product_id
        self.firmware_bcd = firmware_bcd
        self.detector = detector or gr1_czt()
        self.gain = gain
        self.bias = bias
        self.lld_channel = lld_channel
        self.dead_time_s = dead_time_s
        self.counters = DeviceCounters()
        self._rng = np.random.default_rng(seed)
        self._bases: dict[tuple[tuple[float, ...], Background | None], SpectrumBasis] = {}
        self._sampler = EventSampler(np.zeros(self.detector.n_channels), self._rng)
        self.expected_cps = np.zeros(self.detector.n_channels)
        self._t_s = 0.0
        self._last_event_s = -np.inf

    @property
    def model(self) -> str:
        return proto.MODELS[self.product_id]

    # --- rates ---------------------------------------------------------------------------

    def _basis(self, energies: tuple[float, ...], background: Background | None) -> SpectrumBasis:
        key = (energies, background)
        basis = self._bases.get(key)
        if basis is None:
            basis = SpectrumBasis(self.detector, energies, background)
            if len(self._bases) >= MAX_CACHED_BASES:  # bounded: callers may vary the background
                self._bases.pop(next(iter(self._bases)))
            self._bases[key] = basis
        return basis

    def set_rates(
        self,
        lines: Sequence[GammaLine] = (),
        *,
        source_cps: float | None = None,
        photopeak_cps: float | None = None,
        background: Background | None = DEFAULT_BACKGROUND,
    ) -> float:
        """Set what the detector sees; returns the expected detected rate (before LLD, dead time).

        `lines` alone: their `rate_cps` are photons/s incident on the detector. With
        `source_cps` (what `sim.field.Field.rate_cps` gives: detected counts/s from the source)
        the lines only set the relative intensities and are scaled so that all their counts sum
        to `source_cps`; with `photopeak_cps`, so that their full-energy peaks sum to it (a
        source rate without lines means Cs-137). Scattered radiation from the field, if the
        simulator has it, goes into `background` (its continuum).
        """
        if source_cps is not None and photopeak_cps is not None:
            raise ValueError("give source_cps or photopeak_cps, not both")
        target = source_cps if source_cps is not None else photopeak_cps
        if target is not None and not 0.0 <= target < 1e9:
            raise ValueError(f"rate {target} cps must be >= 0 and finite")
        if target is not None and not lines:
            lines = (GammaLine(CS137_KEV, 1.0),)
        energies = tuple(line.energy_keV for line in lines)
        basis = self._basis(energies, background)
        rates = np.array([line.rate_cps for line in lines], dtype=float)
        if target is not None:
            per = (
                basis.detected_per_incident()
                if source_cps is not None
                else basis.photopeak_per_incident()
            )
            unit = float(rates @ per) if rates.size else 0.0
            rates = rates * (target / unit) if unit > 0 else rates * 0.0
        self.expected_cps = basis.spectrum(rates)
        self._sampler = EventSampler(self.expected_cps, self._rng)
        return self._sampler.total_rate_cps

    # --- events ------------------------------------------------------------------------

    def generate(self, dt_s: float) -> list[bytes]:
        """Event reports for the next `dt_s` seconds of device time."""
        times, channels = self._sampler.sample(dt_s)
        times = times + self._t_s
        self._t_s += dt_s
        if not times.size:  # most ticks at field rates: skip the per-array numpy overhead
            return []
        above = channels >= self.lld_channel
        self.counters.below_lld += int(channels.size - np.count_nonzero(above))
        times, channels = times[above], channels[above]
        keep = nonparalyzable_keep(times, self.dead_time_s, self._last_event_s)
        self.counters.lost_dead_time += int(keep.size - np.count_nonzero(keep))
        times, channels = times[keep], channels[keep]
        if times.size:
            self._last_event_s = float(times[-1])
        reports = proto.encode_events(channels)
        self.counters.events += int(channels.size)
        self.counters.reports += len(reports)
        return reports

    # --- control reports ---------------------------------------------------------------

    def handle_get(self, report_id: int, length: int) -> bytes:
        """Answer a get request; raises `ControlRefused` as the device would stall."""
        self.counters.control_requests += 1
        values: dict[int, int | str] = {
            proto.Report.GET_GAIN: self.gain,
            proto.Report.GET_BIAS: self.bias,
            proto.Report.GET_LLD: self.lld_channel,
            proto.Report.GET_FIRMWARE: self.firmware_bcd,
            proto.Report.GET_SERIAL: self.serial,
        }
        if report_id not in values:
            self.counters.control_refused += 1
            raise ControlRefused(errno.EPIPE, f"no get report 0x{report_id:02X}")
        report = proto.encode_control(report_id, values[report_id])
        if length < len(report):
            self.counters.control_refused += 1
            raise ControlRefused(
                errno.EINVAL, f"buffer of {length} for a {len(report)}-byte report"
            )
        return report

    def handle_set(self, data: bytes) -> None:
        """Apply a set report; raises `ControlRefused` for unknown or malformed reports."""
        self.counters.control_requests += 1
        if not data or data[0] not in proto.SET_REPORTS:
            self.counters.control_refused += 1
            raise ControlRefused(errno.EPIPE, f"no set report {data[:1].hex() or 'empty'}")
        try:
            report_id, value = proto.decode_control(data)
        except proto.ProtocolError as exc:
            self.counters.control_refused += 1
            raise ControlRefused(errno.EINVAL, str(exc)) from exc
        assert isinstance(value, int)
        if report_id in (proto.Report.SET_LLD, proto.Report.SET_LLD_LEGACY):
            self.lld_channel = value
        elif report_id == proto.Report.SET_GAIN:
            self.gain = value
        elif report_id == proto.Report.SET_BIAS:
            self.bias = value
