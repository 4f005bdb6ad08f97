"""ROI counts of a GR1 survey over sources of several nuclides, drawn through the emulators'
detector physics. Pure (seeded draws, no I/O).

Why: what the CZT's net photopeak counts do where another nuclide's Compton continuum lies
under the peak cannot be seen in the fast simulator's ideal photopeak channels, and a mesh
demo takes minutes per run. Here each window's spectrum is the GR1 response model the
emulators use (`gamma_response.py`: photopeaks with their tails, Klein–Nishina continua,
escape lines) to the lines of every source at the simulator's field there
(`shared/radiation_field.py`: `strength_cps_at_1m` the counted gross rate, 1/R², air), scaled
to incident photons as the emulated world does (`scene.py`); the channels are Poisson-drawn,
and each ROI's counts, continuum and variance come from the sensor's side-window code
(`services/sensor_czt/net_roi.py`). Nothing here uses the estimator's g(d) or likelihood, so
its tests and experiments (`bench/exp_continuum.py`) can use these counts as independent data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.sensor_czt.accumulator import rois_around
from services.sensor_czt.gr1 import NOMINAL_FWHM_MODEL_KEV
from services.sensor_czt.net_roi import net_windows
from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
from services.sim.scene import scene_lines
from shared.devices.gr1.protocol import DEFAULT_LLD_CHANNEL
from shared.radiation_field import Field, PointSource

WINDOW_S = 0.1
SPEED_MPS = 2.0
ROI_LINES = (("cs137_662", 661.657), ("co60_1173", 1173.228), ("co60_1332", 1332.492))


@dataclass(frozen=True)
class RoiSurvey:
    """Per window: position, live time, and per ROI name the counts, continuum and its
    variance (the sensor's `counts`, `counts − net_counts`, `net_var − counts`)."""

    east_m: np.ndarray
    north_m: np.ndarray
    live_time_s: np.ndarray
    counts: dict[str, np.ndarray]
    continuum: dict[str, np.ndarray]
    continuum_var: dict[str, np.ndarray]


def lanes(area_min_m: tuple[float, float], area_max_m: tuple[float, float], spacing_m: float):
    """A lawnmower east–west, lanes half a spacing inside the area, one window per 0.2 m."""
    step = SPEED_MPS * WINDOW_S
    xs, ys = [], []
    rows = np.arange(area_min_m[1] + spacing_m / 2, area_max_m[1], spacing_m)
    for i, north in enumerate(rows):
        x = np.arange(area_min_m[0], area_max_m[0] + 1e-9, step)
        xs.append(x if i % 2 == 0 else x[::-1])
        ys.append(np.full(x.size, north))
    return np.concatenate(xs), np.concatenate(ys)


def draw_survey(
    sources: list[tuple[str, tuple[float, float], float]],
    east_m: np.ndarray,
    north_m: np.ndarray,
    seed: int,
) -> RoiSurvey:
    """Draw the ROI counts of a GR1 at each point; sources as (nuclide, position, gross cps
    at 1 m). No natural background: the continuum under 662 keV is the Co-60's alone."""
    detector = gr1_czt()
    nuclides = list(dict.fromkeys(n for n, _, _ in sources))
    scene = scene_lines(nuclides)
    unit = np.stack(
        [expected_spectrum(detector, [GammaLine(e, 1.0)]).total_cps for e in scene.energies_keV]
    )  # counts/s per channel per incident photon/s of each line
    counted_per_decay = scene.intensity @ unit[:, DEFAULT_LLD_CHANNEL:].sum(axis=1)
    field = Field(
        sources=tuple(PointSource(p, s, nuclide=n) for n, p, s in sources), background_cps=0.0
    )
    per_source = field.source_rates_cps(east_m, north_m)  # (sources, windows) counted cps
    per_nuclide = np.zeros((len(nuclides), east_m.size))
    for k, (name, _, _) in enumerate(sources):
        per_nuclide[nuclides.index(name)] += per_source[k]
    decays = per_nuclide / counted_per_decay[:, None]
    incident = decays.T @ scene.intensity  # (windows, lines) photons/s
    rois = rois_around(ROI_LINES, NOMINAL_FWHM_MODEL_KEV)
    windows = net_windows(rois, detector.energy_cal_keV, detector.n_channels)
    used = (windows.roi | windows.left | windows.right).any(axis=0)
    lam = incident @ unit[:, used] * WINDOW_S
    rng = np.random.default_rng(seed)
    channels = np.zeros((east_m.size, detector.n_channels))
    channels[:, used] = rng.poisson(lam)
    gross, net, var = (np.stack(a) for a in zip(*(windows.net(c) for c in channels), strict=True))
    names = [r.name for r in rois]
    return RoiSurvey(
        east_m=east_m,
        north_m=north_m,
        live_time_s=np.full(east_m.size, WINDOW_S),
        counts={n: gross[:, i] for i, n in enumerate(names)},
        continuum={n: np.maximum(gross[:, i] - net[:, i], 0.0) for i, n in enumerate(names)},
        continuum_var={n: np.maximum(var[:, i] - gross[:, i], 0.0) for i, n in enumerate(names)},
    )
