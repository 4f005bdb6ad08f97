"""Ground-station mission products: how long `write_products` takes for a 3-drone 150 s mission.

The recording is the unit tests' synthetic spiral survey (3 drones, CZT and CLYC fused at
10 Hz each: 9000 fused measurements, 4500 fixes, 15 CZT periods and 15 cumulative CLYC spectra
per drone). Measured: the first call in this process (`cold_s`, includes importing scipy,
matplotlib, contourpy, rasterio), then the median of `--runs` calls (`warm_p50_s`), and the
median of `map_survey` alone (the map and contour the service computes before closing the
MCAP). Anchor, in the same run: the two tables the station wrote before the map products
(`measurements.csv` and `track.csv`), so the ratio says what the new products cost on top.

    /work/venv/bin/python bench/ground_products.py [--json] [--runs N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from services.ground_station.products import (  # noqa: E402
    ProductOptions,
    map_survey,
    write_products,
)
from services.ground_station.track import track_from_fixes, write_measurements  # noqa: E402
from shared.tracks import write_track  # noqa: E402
from tests.services.ground_station.synthetic import spiral_recording  # noqa: E402


def _time(fn, runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    rec = spiral_recording()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        counter = iter(range(10_000))

        def products() -> None:
            write_products(rec, base / f"p{next(counter)}", ProductOptions(), lost=0)

        def anchor() -> None:
            out = base / f"a{next(counter)}"
            out.mkdir()
            write_measurements(out / "measurements.csv", rec)
            write_track(out / "track.csv", track_from_fixes(rec)[0])

        cold = _time(products, 1)[0]
        warm = _time(products, args.runs)
        survey = _time(lambda: map_survey(rec), args.runs)
        base_s = _time(anchor, args.runs)
    result = {
        "fused_measurements": sum(len(v) for v in rec.fused.values()),
        "cold_s": round(cold, 3),
        "warm_p50_s": round(statistics.median(warm), 3),
        "map_survey_p50_s": round(statistics.median(survey), 3),
        "anchor_tables_p50_s": round(statistics.median(base_s), 3),
        "ratio_warm_to_anchor": round(statistics.median(warm) / statistics.median(base_s), 2),
        "runs": args.runs,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>24}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
