"""The CZT pipeline's memory is bounded: what it holds after hours is what it held at minutes.

tracemalloc over simulated spectrum periods, not a timed run: the chunks come from the GR1
emulator's physical response model (`GR1Device`, Cs-137 at field rates over the default
background), not from the spectra library the analyzer uses. The peak analyzer is the part of
the service that keeps history (its sliding window, and the gain-drift tracker's 600 s
window of live time, 120 periods of 5 s); the accumulator keeps none.
"""

from __future__ import annotations

import gc
import tracemalloc
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from services.sensor_czt.accumulator import Accumulator, default_rois
from services.sensor_czt.gr1 import NOMINAL_ENERGY_CAL_KEV, NOMINAL_FWHM_MODEL_KEV
from services.sensor_czt.peaks import Chunk, PeakAnalyzer
from services.sim.emulators.gr1 import GR1Device
from services.sim.gamma_response import GammaLine
from shared.devices.gr1 import protocol as proto

PERIOD_S = 5.0
DRIFT_WINDOW_S = 600.0
FIELD_CPS = 500.0
"""The demo's Cs-137 rate at the contour (the world's GR1 in `radswarm demo`)."""
MB = 1024 * 1024


def _field_chunks(n: int) -> list[Chunk]:
    """n consecutive 5 s periods of an emulated GR1-A at field rates (decoded as the driver
    does, binned into the 4096 channels)."""
    device = GR1Device("M1", seed=31)
    device.set_rates([GammaLine(661.657, 1.0)], source_cps=FIELD_CPS)
    out = []
    for k in range(n):
        channels = proto.decode_reports(device.generate(PERIOD_S)).channels
        counts = np.bincount(channels, minlength=proto.N_CHANNELS).astype(np.int64)
        live = PERIOD_S - counts.sum() * proto.DEAD_TIME_PER_EVENT_S
        out.append(Chunk(int(k * PERIOD_S * 1e9), PERIOD_S, live, counts))
    return out


def _traced_after(steps: Iterator[None], marks: list[int]) -> list[int]:
    """Bytes traced (after a collection) once `marks[i]` steps have run, for each mark."""
    out = []
    done = 0
    for mark in marks:
        for _ in range(mark - done):
            next(steps)
        done = mark
        gc.collect()
        out.append(tracemalloc.get_traced_memory()[0])
    return out


def _traced(make_steps: Callable[[], Iterator[None]], marks: list[int]) -> list[int]:
    tracemalloc.start()
    try:
        return _traced_after(make_steps(), marks)
    finally:
        tracemalloc.stop()


@pytest.fixture(scope="module")
def chunks() -> list[Chunk]:
    n_window = round(DRIFT_WINDOW_S / PERIOD_S)
    # a pool of distinct periods, cycled: the memory depends on their sizes, not their order
    return _field_chunks(n_window // 4)


def test_the_peak_analyzer_holds_under_1_mb_and_stops_growing_at_its_window(chunks) -> None:
    """Ten minutes of periods fill the drift tracker's window; as float64 copies that was
    3.9 MB (23.6 MB/h over the service's first ten minutes, the slope `bench/soak.py` saw);
    then ten minutes more must add nothing."""
    n_window = round(DRIFT_WINDOW_S / PERIOD_S)
    analyzer = PeakAnalyzer(
        n_chunks=6,
        n_channels=proto.N_CHANNELS,
        energy_cal_keV=NOMINAL_ENERGY_CAL_KEV,
        fwhm_model_keV=NOMINAL_FWHM_MODEL_KEV,
        drift_window_s=DRIFT_WINDOW_S,
    )

    per_call = n_window // 4

    def steps() -> Iterator[None]:
        k = 0
        while True:  # 150 s of periods a call: one analysis, 30 tracker updates
            analyzer.update([chunks[(k + i) % len(chunks)] for i in range(per_call)])
            k += per_call
            yield

    warm, full, later = _traced(steps, [1, 4, 8])  # 150 s, 600 s (full), 1200 s
    filled = full - warm
    assert filled < 1 * MB, f"the drift window holds {filled / MB:.2f} MB of 600 s of spectra"
    assert later - full < 0.05 * MB, f"grew {(later - full) / 1024:.0f} KiB after the window"


def test_the_accumulator_holds_nothing_per_window(chunks) -> None:
    """Ten minutes of 10 Hz windows through the accumulator (events, close, spectrum, reset
    each 5 s) after the first: the traced memory is what it was after that first minute."""
    acc = Accumulator(
        uas_id="u1",
        sensor_id="czt-M1",
        start_t_ns=0,
        energy_cal_keV=NOMINAL_ENERGY_CAL_KEV,
        rois=default_rois(NOMINAL_FWHM_MODEL_KEV),
        window_ns=100_000_000,
        dead_time_s=proto.DEAD_TIME_PER_EVENT_S,
        dose=True,
    )
    per_window = [np.repeat(np.arange(proto.N_CHANNELS), c.counts) for c in chunks]
    rng = np.random.default_rng(5)

    def steps() -> Iterator[None]:
        t_ns = 0
        while True:
            for _ in range(50):  # one 5 s period of 10 Hz windows
                events = per_window[rng.integers(len(per_window))]
                acc.add(events[rng.integers(events.size, size=events.size // 50)], t_ns)
                t_ns += 100_000_000
                acc.flush(t_ns)
            acc.spectrum(t_ns, 0)
            acc.reset_spectrum(t_ns)
            yield

    minute, later = _traced(steps, [12, 132])
    assert later - minute < 0.05 * MB, f"grew {(later - minute) / 1024:.0f} KiB in 10 min"
