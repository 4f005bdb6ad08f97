"""Seed Fig. 11: contour mapping with and without spinning the formation.

cs137_contour (18 m contour) and the same source at 5000 cps (a 6 m contour, where a 3-member
estimate is most direction-dependent), with the seed's noise model (±2.5 m radius jitter) and
with Poisson counts; the centre's cruise speed is fixed at 1.3 m/s so only the spin differs.
Run: python bench/exp_spin.py [--json] [--seeds N]
"""

from __future__ import annotations

import argparse

from exp_common import ROOT, plot_run, report, sweep

CRUISE = {"cruise_speed_mps": 1.3}


def variants() -> dict[str, dict]:
    """Both sensor models; the demo's 18 m contour and a 6 m one (3 × the formation radius)."""
    out = {}
    for level, size in ((500.0, "18 m"), (5000.0, "6 m")):
        for model in ("radius_jitter", "poisson"):
            for label, spin in (("no spin", 0.0), ("adaptive spin", None)):
                mission = {"contour_cps": level}
                if spin is not None:
                    mission["spin_rate_radps"] = spin
                out[f"{size} contour, {model}, {label}"] = {
                    "sensor": {"model": model},
                    "mission": mission,
                    "controller": CRUISE,
                }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of markdown")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    rows = sweep("cs137_contour", args.seeds, variants())
    for label, spin in (("nospin", 0.0), ("spin", None)):
        mission = {} if spin is None else {"spin_rate_radps": spin}
        plot_run(
            "cs137_contour",
            ROOT / f"docs/img/exp_spin_{label}.png",
            seed=0,
            title=f"Fig. 11: radius jitter ±2.5 m, {label}",
            sensor={"model": "radius_jitter"},
            mission=mission,
            controller=CRUISE,
        )
    report(rows, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
