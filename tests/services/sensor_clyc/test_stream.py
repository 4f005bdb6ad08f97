"""The live-stream accumulator the service feeds buffer by buffer."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from services.sensor_clyc.stream import ClycStream
from shared.devices.emorpho.listmode import BUFFER_BYTES
from tests.clyc_helpers import as_bytes, buffer_words, capture


def test_windows_add_up_to_the_capture() -> None:
    data, truth = capture(fom=2.3)
    stream = ClycStream(kev_per_bin=1.25)
    windows = []
    for i in range(0, len(data), BUFFER_BYTES):
        stream.add(data[i : i + BUFFER_BYTES])
        if (i // BUFFER_BYTES) % 10 == 9:
            windows.append(stream.take_window())
    windows.append(stream.take_window())
    assert sum(w.gammas + w.neutrons for w in windows) == truth.events
    assert sum(w.real_time_s for w in windows) == pytest.approx(truth.duration_s, rel=0.01)
    assert all(w.clock_start <= w.clock_end for w in windows)
    assert all(a.clock_end == b.clock_start for a, b in itertools.pairwise(windows))
    neutrons = sum(w.neutrons for w in windows)
    assert 0.9 * truth.neutrons < neutrons <= 1.01 * truth.neutrons
    late = windows[-2]  # the model has converged by now
    assert late.estimate.status == "ok"
    assert late.neutron_cps == pytest.approx(1000.0, rel=0.2)
    assert int(stream.spectrum.sum()) == sum(w.gammas for w in windows)
    assert np.array_equal(sum(w.gamma_spectrum for w in windows), stream.spectrum)


def test_corrupt_buffers_are_counted_in_the_window() -> None:
    stream = ClycStream()
    stream.add(as_bytes(buffer_words([(100, 10, 1)], tail=2000)))
    stream.add(as_bytes(buffer_words([(100, 10, 1), (0, 0, 5)])))
    w = stream.take_window()
    assert w.errors == 2 and w.gammas == 1 and w.neutrons == 0
    assert stream.take_window().errors == 0
