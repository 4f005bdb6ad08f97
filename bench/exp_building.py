"""Seed Fig. 16: contour mapping in a gridded field with a concrete building.

The seed used an MCNP mesh tally (100 m × 100 m × 32 m, five 3–6 MeV sources, a concrete
building) at 15 m height. No MCNP here: `make_building_grid` computes a comparable 2-D map with
the simulator's own physics — five point sources, air attenuation, a concrete box — plus a
scattered component (5 % of the direct field blurred over 5 m, standing in for buildup and
skyshine that fill the shadow in a transport calculation), and writes it in the `.npz` grid
format (`x_m`, `y_m`, `rate_cps`). The shipped scenario `building_grid.toml` uses that file.

Run: python bench/exp_building.py [--json] [--seeds N] [--regenerate]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from exp_common import ESTIMATORS, ROOT, SCENARIOS, plot_run, report, sweep

GRID = SCENARIOS / "building_field.npz"
BUILDING_MIN_M = (40.0, 40.0)
BUILDING_MAX_M = (60.0, 50.0)
MU_CONCRETE_4MEV_PER_M = 7.5  # μ/ρ ≈ 0.0327 cm²/g × 2.3 g/cm³ at ~4 MeV
SOURCES = (
    ((30.0, 62.0), 1.0e5),
    ((48.0, 72.0), 6.0e4),
    ((72.0, 62.0), 8.0e4),
    ((62.0, 28.0), 5.0e4),
    ((25.0, 25.0), 4.0e4),
)


def make_building_grid(path: Path = GRID, step_m: float = 1.0) -> Path:
    """Write the building field grid (0–100 m both axes) to `path`."""
    from scipy.ndimage import gaussian_filter

    from shared.radiation_field import BoxObstacle, Field, PointSource

    field = Field(
        sources=tuple(PointSource(p, s) for p, s in SOURCES),
        obstacles=(BoxObstacle(BUILDING_MIN_M, BUILDING_MAX_M, MU_CONCRETE_4MEV_PER_M),),
        background_cps=3.0,
        air_mu_per_m=0.004,  # 3–6 MeV in air
        min_distance_m=1.0,
    )
    x = np.arange(0.0, 100.0 + step_m / 2, step_m)
    y = np.arange(0.0, 100.0 + step_m / 2, step_m)
    gx, gy = np.meshgrid(x, y)
    direct = field.rate_cps(gx, gy)
    scattered = 0.05 * gaussian_filter(direct, sigma=5.0 / step_m, mode="nearest")
    np.savez_compressed(path, x_m=x, y_m=y, rate_cps=(direct + scattered).astype(np.float64))
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of markdown")
    parser.add_argument("--regenerate", action="store_true", help="rewrite the grid file")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    if args.regenerate or not GRID.exists():
        make_building_grid()
    rows = sweep("building_grid", args.seeds, ESTIMATORS)
    plot_run(
        "building_grid",
        ROOT / "docs/img/exp_building.png",
        seed=0,
        title="Fig. 16: building grid field, 400 cps contour (lsq)",
    )
    report(rows, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
