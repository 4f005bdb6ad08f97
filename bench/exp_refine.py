"""What the refinement pass gains: the same spare flight time spent orbiting the least certain
source against spending it on more of the mission.

Three arms per scenario and seed (`radswarm sim run`'s simulator and estimator,
bench/exp_localize.py's matching and scoring):
* `mission`: the shipped scenario as it is;
* `longer`: the mission `--spare-s` longer (a contour: duration_s + spare; a survey: the same
  lanes, then the formation holds — it has nothing left to fly);
* `refine`: the mission, then `[mission] refine_s = spare` of orbits (docs/localization.md).
`longer` and `refine` fly the same time, so the difference is what the refinement is worth.
Per arm: found / spurious, position and strength errors, 95 % coverage, and the weakest true
source's position error, 95 % semi-major axis and strength error (medians, max over seeds).

Run: python bench/exp_refine.py [--json] [--seeds N] [--spare-s S] [--scenario NAME ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable

import msgspec
from exp_localize import cell, score, summarise

from shared.scenario import Scenario

SCENARIOS = ("three_sources",)


def arms(spare_s: float) -> dict[str, Callable[[Scenario], Scenario] | None]:
    def longer(s: Scenario) -> Scenario:
        return msgspec.structs.replace(s, duration_s=s.duration_s + spare_s)

    def refine(s: Scenario) -> Scenario:
        return msgspec.structs.replace(
            s, mission=msgspec.structs.replace(s.mission, refine_s=spare_s)
        )

    return {"mission": None, "longer": longer, "refine": refine}


def weakest(runs: list[dict]) -> dict:
    """The weakest true source of each run: its errors and ellipse, over the seeds."""
    rows = [min(r["per_source"], key=lambda p: p["strength_cps_at_1m"]) for r in runs]
    found = [p for p in rows if p["pos_err_m"] is not None]

    def med(key: str) -> float | None:
        vals = [p[key] for p in found if p[key] is not None]
        return statistics.median(vals) if vals else None

    def top(key: str) -> float | None:
        vals = [p[key] for p in found if p[key] is not None]
        return max(vals) if vals else None

    return {
        "weakest_found": len(found),
        "weakest_pos_err_m_median": med("pos_err_m"),
        "weakest_pos_err_m_max": top("pos_err_m"),
        "weakest_major_m_median": med("major_m"),
        "weakest_strength_err_median": med("strength_err"),
        "weakest_strength_err_max": top("strength_err"),
        "weakest_covered": sum(bool(p["covered"]) for p in found),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--spare-s", type=float, default=60.0)
    parser.add_argument("--scenario", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args()
    rows = []
    for name in args.scenario:
        for arm, adjust in arms(args.spare_s).items():
            runs = [score(name, k, adjust) for k in range(args.seeds)]
            rows.append(
                {"arm": arm, "spare_s": args.spare_s, **summarise(name, runs), **weakest(runs)}
            )
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0

    f = cell
    print(
        "| scenario | arm | found / true | spurious | position error median / max (m) | "
        "strength error median / max | in 95 % ellipse | weakest: position error median / max (m) "
        "| weakest: 95 % semi-major median (m) | weakest: strength error median / max |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['scenario']} | {r['arm']} | {r['found']} / {r['true_total']} | "
            f"{r['spurious']} | "
            f"{f(r['pos_err_m_median'])} / {f(r['pos_err_m_max'])} | "
            f"{f(r['strength_err_median'], True)} / {f(r['strength_err_max'], True)} | "
            f"{f(r['coverage_95'], True)} | "
            f"{f(r['weakest_pos_err_m_median'])} / {f(r['weakest_pos_err_m_max'])} | "
            f"{f(r['weakest_major_m_median'])} | "
            f"{f(r['weakest_strength_err_median'], True)} / "
            f"{f(r['weakest_strength_err_max'], True)} |"
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
