"""A photopeak channel's strength converts back to the CZT gross rate the world emitted.

The pipeline is the fleet's: the world's emulated GR1 spectrum of a nuclide at a known gross
rate (`WorldDrone.set_czt_scene`, the emulator's response model and the line library's decay
proportions), the CZT service's ROIs and side-window net (`rois_around`, `Accumulator`'s
`net_windows`), and the ground's channel spec (`channel_spec` with the launcher's detector
model). The net the sensor would report, times `to_gross`, must be the gross rate set, within
the line library's rounding; a calibration on the full photopeak instead misses the CZT's
low-energy tail (~9 % for Cs-137) and the side windows' share of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.commands.ground import czt_counts_per_photon
from services.ground_station.sources import channel_spec
from services.sensor_czt.accumulator import rois_around
from services.sensor_czt.gr1 import NOMINAL_FWHM_MODEL_KEV
from services.sensor_czt.net_roi import net_windows
from services.sim.world import World
from shared.scenario import build_field, parse_scenario
from shared.spectra.roi_lines import roi_lines

GROSS_CPS = 2000.0


@pytest.mark.parametrize("nuclide", ["Cs137", "Co60"])
def test_net_times_to_gross_is_the_gross_rate(tmp_path: Path, nuclide: str) -> None:
    doc = {
        "duration_s": 10.0,
        "field": {
            "background_cps": 0.0,
            "sources": [{"position_m": [0.0, 0.0], "strength_cps_at_1m": 1e4, "nuclide": nuclide}],
        },
        "swarm": {"n_uas": 1, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
        "mission": {"mode": "seek"},
    }
    scenario = parse_scenario(doc)
    world = World(scenario, build_field(scenario, tmp_path), tmp_path, n_drones=1)
    world.build()
    drone = world.drones[0]
    counted = np.zeros(len(world.scene.nuclides))
    counted[world.scene.nuclides.index(nuclide)] = GROSS_CPS
    drone.set_czt_scene(world.scene, counted, 0.0)
    device = drone.czt.device
    spectrum = device.expected_cps.copy()
    spectrum[: device.lld_channel] = 0.0
    assert spectrum.sum() == pytest.approx(GROSS_CPS, rel=1e-6)
    rois = rois_around(roi_lines(nuclide), NOMINAL_FWHM_MODEL_KEV)
    net = net_windows(rois, device.detector.energy_cal_keV, device.detector.n_channels)
    net_cps = float(net.net(spectrum)[1].sum())
    windows = sorted((r.lo_keV, r.hi_keV) for r in rois)
    spec = channel_spec(nuclide, windows, [nuclide], czt_counts_per_photon)
    assert net_cps * spec.to_gross == pytest.approx(GROSS_CPS, rel=0.01)


def test_an_unknown_detector_gives_no_conversion() -> None:
    spec = channel_spec("Cs137", [(640.0, 684.0)], ["Cs137"], None)
    assert spec.to_gross == 1.0 and spec.cps_at_1m_per_mbq is None
