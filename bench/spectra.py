"""Benchmark: search + fit + identification of one 4096-channel CZT spectrum.

`python bench/spectra.py --json` prints one JSON object. The spectrum is synthetic and
seeded: Cs-137 and Co-60 sources on K-40/U/Th background at GR1 resolution (1.9 % at
662 keV), 0.75 keV/channel. Reported: the median of `analyze` (search + fit + ID) with the
detector preset given (`analyze_ms_p50`), the stages separately (as `analyze` runs them: search
plan and line tables cached per setup, cumulative counts shared), peak memory by
tracemalloc, and an anchor timed in the same run, interleaved with `analyze` so both see the
same load — 100 small numpy operations on spectrum-sized arrays, the kind of work (and
per-call overhead) the analysis does — with the ratio to it, so runs on different or busy
machines compare. The same medians in CPU time of this thread (`*_cpu_*`) leave out the time
other jobs take on a loaded machine; the 1-minute load average says how loaded it was.
Resident memory is measured in fresh interpreters: after `import shared.spectra`, after one
`analyze`, and after importing the two sensor services' driver modules, with `import numpy`
alone as the anchor and the ratios to it. If becquerel (LBNL) is importable, its PeakFinder
runs on the same spectrum and its time and the ratio are printed; this project does not
install it (24 packages, numba and pandas among them), so by default the JSON says it is
absent. `--id-sweep czt clyc nai csi` instead prints identification sweeps (false threats on
background, first-threat recall on sources; see `id_sweep`), `--as-files` with it analyses them
as the CLI does a file without a resolution (no preset, resolution estimated), and
`--gr1-sweep` runs the sweep through the emulator's physical GR1 response (`gr1_sweep`), and
`--field-sweep` every nuclide of the table through it, bare and shielded (`field_sweep`;
`--incident-lines` for incident lines independent of the table, `--compare-library` for a
before/after against another table).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from shared.spectra import EnergyCalibration, analyze
from shared.spectra.analysis import band_plan_for
from shared.spectra.fit import cumulative, fit_peaks_cum
from shared.spectra.identify import identify
from shared.spectra.presets import get_preset
from shared.spectra.search import search_channels, search_floor
from shared.spectra.synthetic import (
    SOURCE_NUCLIDES,
    Line,
    norm_background,
    reference_czt_spectrum,
    synthesize,
)


def _median_ms(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def _interleaved_ms(fn, anchor, n: int, clock=time.perf_counter) -> tuple[list, list]:
    """Time ``fn`` and ``anchor`` alternately, so both see the same machine load.

    ``clock`` is wall time by default; ``time.thread_time`` (CPU time of this thread) leaves
    out the time the scheduler gives other jobs, which dominates on a loaded shared machine.
    """
    t_fn, t_anchor = [], []
    for _ in range(n):
        t0 = clock()
        fn()
        t1 = clock()
        anchor()
        t2 = clock()
        t_fn.append((t1 - t0) * 1e3)
        t_anchor.append((t2 - t1) * 1e3)
    return t_fn, t_anchor


def _anchor_ops(counts: np.ndarray) -> None:
    """A fixed mix of 100 small numpy operations on spectrum-sized arrays: the kind of work
    (and per-call overhead) the analysis does, as a yardstick for this machine right now."""
    a = counts
    for _ in range(25):
        b = a * 0.5
        c = np.maximum(b, 1.0)
        d = np.convolve(c[:512], np.ones(9), mode="valid")
        a = a + d.sum() * 0.0


# Run in a fresh interpreter: prints resident memory (MB) now, from /proc/self/statm, and the
# peak (VmHWM of /proc/self/status; not ru_maxrss, which Linux carries over from the forking
# parent across exec), after importing the modules named and optionally one `analyze` of the
# counts in a .npy file (the onboard path: counts in, calibration and preset known).
_RSS_CHILD = """
import os, sys
def rss():
    with open("/proc/self/statm") as f:
        now = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    with open("/proc/self/status") as f:
        hwm = next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM:")) / 1024
    return now, hwm
import importlib, json
for name in sys.argv[2:]:
    importlib.import_module(name)
out = {"import": rss()}
if sys.argv[1]:
    import numpy as np
    from shared.spectra import EnergyCalibration, Spectrum, analyze, get_preset
    counts = np.load(sys.argv[1])
    spectrum = Spectrum(counts, 600.0, 600.0, calibration=EnergyCalibration.linear(0.75))
    analyze(spectrum, get_preset("czt"))
    out["analyze"] = rss()
print(json.dumps(out))
"""


def _child_rss(modules: list[str], counts_npy: str = "") -> dict[str, tuple[float, float]]:
    """(resident MB, peak resident MB) of a fresh interpreter after importing ``modules``."""
    out = subprocess.run(
        [sys.executable, "-c", _RSS_CHILD, counts_npy, *modules],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout)


def memory(counts: np.ndarray) -> dict[str, object]:
    """Resident memory of fresh interpreters: numpy alone (the anchor), `shared.spectra`,
    one `analyze`, and the two onboard sensor services' driver modules (what they import)."""
    base = _child_rss(["numpy"])["import"]
    with tempfile.TemporaryDirectory() as tmp:
        npy = str(Path(tmp) / "counts.npy")
        np.save(npy, counts)
        spectra = _child_rss(["numpy", "shared.spectra"], npy)
    czt = _child_rss(["services.sensor_czt.driver"])["import"]
    clyc = _child_rss(["services.sensor_clyc.sensor"])["import"]
    imp, ana = spectra["import"], spectra["analyze"]
    return {
        "numpy_rss_mb": round(base[0], 1),
        "import_rss_mb": round(imp[0], 1),
        "analyze_rss_mb": round(ana[0], 1),
        "analyze_maxrss_mb": round(ana[1], 1),
        "ratio_import_rss_to_numpy": round(imp[0] / base[0], 2),
        "ratio_analyze_rss_to_numpy": round(ana[0] / base[0], 2),
        "czt_driver_import_rss_mb": round(czt[0], 1),
        "clyc_sensor_import_rss_mb": round(clyc[0], 1),
    }


def _becquerel_ms(counts: np.ndarray, fwhm_662_ch: float, repeat: int) -> dict[str, object]:
    try:
        import becquerel as bq
    except ImportError:
        return {
            "becquerel": "not installed (not trivially available: 24 packages incl. numba, "
            "pandas; this project does not install it)"
        }
    spec = bq.Spectrum(counts=counts)
    kernel = bq.GaussianPeakFilter(882, fwhm_662_ch, fwhm_at_0=0.3 * fwhm_662_ch)

    def run() -> None:
        finder = bq.PeakFinder(spec, kernel)
        finder.find_peaks(min_snr=3.0)

    return {"becquerel_find_peaks_ms_p50": round(_median_ms(run, repeat), 3)}


SWEEP_SOURCES = [*SOURCE_NUCLIDES, "Ra226", "Th232"]


_KIND = {"czt": "CZT", "clyc": "CLYC", "nai": "NaI(Tl)", "csi": "CsI(Tl)", "labr3": "LaBr3"}


# Iron's mass attenuation coefficient (cm²/g, NIST XCOM, with coherent scattering) for
# --shield-cm: sources behind steel lose their low-energy lines first.
_FE_KEV = (
    20,
    30,
    40,
    50,
    60,
    80,
    100,
    150,
    200,
    300,
    400,
    500,
    600,
    800,
    1000,
    1250,
    1500,
    2000,
    3000,
)
_FE_MU_CM2_G = (
    25.7,
    8.18,
    3.63,
    1.96,
    1.2,
    0.59,
    0.37,
    0.196,
    0.146,
    0.110,
    0.094,
    0.084,
    0.078,
    0.068,
    0.060,
    0.054,
    0.050,
    0.043,
    0.036,
)
_FE_G_CM3 = 7.87


def steel_transmission(energy_keV: float, thickness_cm: float) -> float:
    """Fraction of photons of ``energy_keV`` through ``thickness_cm`` of steel (as iron)."""
    log_mu = np.interp(np.log(energy_keV), np.log(_FE_KEV), np.log(_FE_MU_CM2_G))
    return float(np.exp(-np.exp(log_mu) * _FE_G_CM3 * thickness_cm))


def id_sweep(
    detectors: list[str],
    seed: int,
    as_files: bool = False,
    shield_cm: float = 0.0,
    analyze_fn=analyze,
) -> dict[str, object]:
    """Identification quality on synthetic spectra (4096 channels, 0.75 keV/ch, the preset's
    resolution): background only (30 spectra, K/U/Th areas drawn in 100–3000/80–2000/50–1500)
    and each source of ``SWEEP_SOURCES`` 4× on background (the source's strongest line 800–
    20000 counts). A background spectrum fails when any non-NORM nuclide is reported; a source
    spectrum when its nuclide is not the first threat (for Ra226/Th232: the first chain).
    ``as_files``: analysed as `radswarm spectrum analyze` does a file that names its detector
    kind but not its resolution (no preset given; the resolution estimated from the spectrum).
    ``shield_cm``: each source behind that much steel (its strongest line after the shield
    still gets the drawn area). ``analyze_fn`` stands in for ``analyze`` (same signature):
    `tools/spectra_corpus.py` records every analysis of the sweep through it."""
    from shared.spectra.synthetic import nuclide_lines

    cal = EnergyCalibration.linear(0.75)
    out: dict[str, object] = {}
    for det in detectors:
        preset = get_preset(det)

        def run(sp, det=det):
            if as_files:
                sp = dataclasses.replace(sp, resolution=None, detector_kind=_KIND[det])
                return analyze_fn(sp).nuclides
            return analyze_fn(sp, det).nuclides

        rng = np.random.default_rng(seed)
        false = []
        for k in range(30):
            areas = rng.uniform(100, 3000), rng.uniform(80, 2000), rng.uniform(50, 1500)
            lines = norm_background(*(float(a) for a in areas), preset.efficiency)
            sp = synthesize(rng, lines, calibration=cal, resolution=preset.resolution)
            threats = [n.name for n in run(sp) if not n.is_norm]
            if threats:
                false.append([k, threats])
        rng = np.random.default_rng(seed + 1)
        wrong = []
        for src in SWEEP_SOURCES:
            for _ in range(4):
                lines = nuclide_lines(src, 1.0, preset.efficiency)
                lines = [
                    Line(x.energy_keV, x.area * steel_transmission(x.energy_keV, shield_cm))
                    for x in lines
                ]
                scale = float(rng.uniform(800, 20000)) / max(x.area for x in lines)
                lines = [Line(x.energy_keV, x.area * scale) for x in lines]
                lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
                sp = synthesize(rng, lines, calibration=cal, resolution=preset.resolution)
                wrong += _wrong(src, run(sp))
        out[det] = _sweep_summary(false, wrong)
    return out


def _wrong(src: str, nuclides) -> list[list]:
    """[[src, first two threats]] when ``src`` is not the first threat (first chain for
    Ra226/Th232), else []; [[src, first two threats, "tie"]] when the first threat names
    ``src`` among its ties (the spectrum cannot tell them apart, and the result says so)."""
    chains = [n for n in nuclides if n.name in ("Ra226", "Th232")]
    first = [n for n in nuclides if not n.is_norm]
    if src in ("Ra226", "Th232") and chains:
        first = chains
    names = [n.name for n in first]
    if names and names[0] == src:
        return []
    if first and src in first[0].ties:
        return [[src, names[:2], "tie"]]
    return [[src, names[:2]]]


def _sweep_summary(false: list, wrong: list) -> dict[str, object]:
    n_src = 4 * len(SWEEP_SOURCES)
    ties = [w for w in wrong if "tie" in w]
    return {
        "background_false_threat": f"{len(false)}/30",
        "source_first_correct": f"{n_src - len(wrong)}/{n_src}",
        "source_first_tie": f"{len(ties)}/{n_src}",
        "false": false,
        "wrong": wrong,
    }


def gr1_sweep(seed: int, live_time_s: float = 300.0, analyze_fn=analyze) -> dict[str, object]:
    """The sweep through the emulator's physical GR1 response (services/sim/gamma_response:
    CZT hole-trapping tail, CdTe escape peaks, Klein–Nishina continuum, backscatter, and a
    resolution that differs from the CZT preset at low energy), analysed with the `czt`
    preset: 30 backgrounds (continuum, K-40 and U/Th chain photons at drawn rates), and each
    source at 2–100 photons/s on the detector (log-uniform; the weakest are below detection
    in 300 s, so not every miss is a fault). ``analyze_fn`` as in ``id_sweep``."""
    from services.sim.gamma_response import Background, GammaLine, expected_spectrum, gr1_czt
    from shared.spectra.library import load_library
    from shared.spectra.model import Spectrum

    lib, detector, cal = load_library(), gr1_czt(), EnergyCalibration.linear(0.75)

    def incident(name: str, rate_cps: float) -> list:
        n = lib.index(name)
        sel = (lib.line_nuclide == n) & (lib.line_kind != "x") & (lib.line_intensity >= 0.005)
        e, i = lib.line_energy_keV[sel], lib.line_intensity[sel]
        return [GammaLine(float(a), float(rate_cps * b)) for a, b in zip(e, i, strict=True)]

    def run(rng, lines, background):
        mu = expected_spectrum(detector, lines, background).total_cps * live_time_s
        counts = rng.poisson(mu).astype(float)
        counts[: int(25.0 / 0.75)] = 0.0  # the LLD
        sp = Spectrum(counts, live_time_s, live_time_s * 1.01, 0, cal, None, "CZT", "GR1")
        return analyze_fn(sp, "czt").nuclides

    rng = np.random.default_rng(seed)
    false = []
    for k in range(30):
        background = Background(
            continuum_cps=float(rng.uniform(1, 4)), k40_incident_cps=float(rng.uniform(0.5, 3))
        )
        chains = incident("Ra226", float(rng.uniform(0.3, 2)))
        chains += incident("Th232", float(rng.uniform(0.2, 1.5)))
        threats = [n.name for n in run(rng, chains, background) if not n.is_norm]
        if threats:
            false.append([k, threats])
    wrong = []
    for src in SWEEP_SOURCES:
        for _ in range(4):
            rate = float(np.exp(rng.uniform(np.log(2.0), np.log(100.0))))
            lines = incident(src, rate) + incident("Ra226", 0.8) + incident("Th232", 0.5)
            wrong += [[*w, round(rate, 1)] for w in _wrong(src, run(rng, lines, Background()))]
    return {"gr1": _sweep_summary(false, wrong)}


# Shield conditions of `field_sweep`: material and thickness (cm) in front of the source.
FIELD_CONDITIONS: dict[str, tuple[str, float] | None] = {
    "bare": None,
    "steel_2cm": ("iron", 2.0),
    "lead_1cm": ("lead", 1.0),
    "polyethylene_5cm": ("polyethylene", 5.0),
    "water_10cm": ("water", 10.0),
    "body_phantom_18cm": ("water", 18.0),
}
# Of the photons a shield removes, this share reaches the detector as a scattered continuum
# (exponential, e-fold 150 keV above 30 keV): a crude stand-in for buildup, which the
# emulator's response does not model, so shielded spectra carry a raised continuum.
_SCATTER_SHARE, _SCATTER_E_FOLD_KEV = 0.3, 150.0
_MIN_INCIDENT = 1e-3  # photons per decay: weaker incident lines are left out


def _incident_from_raw(path: str) -> tuple[dict[str, list[tuple[float, float]]], str]:
    """Photons per parent decay of every nuclide, from the build script's raw output
    (``tools/build_line_library.py --raw-out``): ICRP-107's lines (pydecay) of each chain
    member times its activity, ENSDF's where ICRP-107 lacks the member. Independent of the
    shipped table: a second evaluation, every line above 20 keV and 0.1 %, x-rays
    included, no selection, grouping or merging."""
    raw = json.loads(Path(path).read_text())
    out: dict[str, list[tuple[float, float]]] = {}
    for name, members in raw["members"].items():
        lines: list[tuple[float, float]] = []
        for member, act in members:
            rec = raw["icrp107"].get(member) or raw["ensdf"].get(member)
            if rec is None:
                continue
            lines += [(e, i * act) for e, i, *_ in rec["photons"] if e >= 20.0]
        out[name] = [(e, i) for e, i in lines if i >= _MIN_INCIDENT]
    return out, "ICRP-107 via the build script's raw output (independent of the table)"


def _incident_from_table(lib) -> tuple[dict[str, list[tuple[float, float]]], str]:
    out = {}
    for n, name in enumerate(lib.names):
        sel = (lib.line_nuclide == n) & (lib.line_kind != "x") & (lib.line_intensity >= 0.005)
        out[name] = list(
            zip(lib.line_energy_keV[sel].tolist(), lib.line_intensity[sel].tolist(), strict=True)
        )
    return out, "the packaged table's own gamma lines (circular: identification reads them)"


def field_sweep(
    seed: int,
    incident_path: str | None = None,
    compare_library: str | None = None,
    repeats: int = 2,
    live_time_s: float = 300.0,
) -> dict[str, object]:
    """Identification on the emulator's physical GR1 response (services/sim/gamma_response)
    for every non-ambient nuclide of the packaged table, bare and behind each shield of
    ``FIELD_CONDITIONS``, on K-40/U/Th background, analysed with the `czt` preset.

    Each source ``repeats`` times, its strongest incident line at 10–100 photons/s before
    the shield (log-uniform; the same draws for every condition and library), 300 s live.
    Reported per library (the packaged one, and ``compare_library`` as "before"): right
    nuclide first on the bare common sources (`SOURCE_NUCLIDES`), at least one true nuclide
    found per condition over all sources, false non-NORM nuclides per spectrum, and false
    threats on 30 backgrounds. A true nuclide counts when it is the reported name or one
    of its ``ties``; a reported non-NORM nuclide is false when the source is neither.
    """
    import sys as _sys

    _sys.path.insert(0, str(Path(__file__).resolve().parent))
    from attenuation import transmission

    from services.sim.gamma_response import Background, GammaLine, expected_spectrum, gr1_czt
    from shared.spectra.library import load_library, parse_library
    from shared.spectra.model import Spectrum

    lib = load_library()
    libs = {"after": lib}
    if compare_library:
        libs["before"] = parse_library(json.loads(Path(compare_library).read_text()))
    incident, incident_note = (
        _incident_from_raw(incident_path) if incident_path else _incident_from_table(lib)
    )
    detector, cal = gr1_czt(), EnergyCalibration.linear(0.75)
    ambient = {lib.names[n] for n in np.flatnonzero(lib.is_ambient)}
    sources = [n for n in lib.names if n not in ambient and incident.get(n)]

    def rate_lines(name: str, decays_cps: float, shield) -> tuple[list, float]:
        out, removed = [], 0.0
        for e, i in incident[name]:
            r = decays_cps * i
            t = 1.0 if shield is None else transmission(shield[0], e, shield[1])
            out.append(GammaLine(float(e), float(r * t)))
            removed += r * (1.0 - t)
        return out, removed

    def chains(u_cps: float, th_cps: float) -> list:
        return rate_lines("Ra226", u_cps, None)[0] + rate_lines("Th232", th_cps, None)[0]

    base_bg = expected_spectrum(detector, chains(0.8, 0.5), Background()).total_cps
    unit: dict[tuple[str, str], np.ndarray] = {}  # expected cps per decay/s, by condition
    for name in sources:
        for cond, shield in FIELD_CONDITIONS.items():
            lines, removed = rate_lines(name, 1.0, shield)
            scatter = Background(
                continuum_cps=_SCATTER_SHARE * removed,
                e_fold_keV=_SCATTER_E_FOLD_KEV,
                min_keV=30.0,
                k40_incident_cps=0.0,
            )
            unit[name, cond] = expected_spectrum(detector, lines, scatter).total_cps

    def spectrum(counts: np.ndarray) -> Spectrum:
        counts[: int(25.0 / 0.75)] = 0.0  # the LLD
        return Spectrum(counts, live_time_s, live_time_s * 1.01, 0, cal, None, "CZT", "GR1")

    rng = np.random.default_rng(seed)
    backgrounds = []
    for _ in range(30):
        bg = Background(
            continuum_cps=float(rng.uniform(1, 4)), k40_incident_cps=float(rng.uniform(0.5, 3))
        )
        lines = chains(float(rng.uniform(0.3, 2)), float(rng.uniform(0.2, 1.5)))
        mu = expected_spectrum(detector, lines, bg).total_cps * live_time_s
        backgrounds.append(spectrum(rng.poisson(mu).astype(float)))
    draws = []  # (source, decays/s, seed of the counts) shared by conditions and libraries
    for name in sources:
        strongest = max(i for _, i in incident[name])
        for _ in range(repeats):
            photons = float(np.exp(rng.uniform(np.log(10.0), np.log(100.0))))
            draws.append((name, photons / strongest, int(rng.integers(2**31))))
    spectra = {
        cond: [
            spectrum(
                np.random.default_rng(s)
                .poisson((unit[name, cond] * decays + base_bg) * live_time_s)
                .astype(float)
            )
            for name, decays, s in draws
        ]
        for cond in FIELD_CONDITIONS
    }
    common = set(SOURCE_NUCLIDES)
    out: dict[str, object] = {
        "incident": incident_note,
        "sources": len(sources),
        "spectra_per_condition": len(draws),
    }
    for label, use_lib in libs.items():
        res: dict[str, object] = {}
        bg_false = [
            [k, [n.name for n in analyze(sp, "czt", library=use_lib).nuclides if not n.is_norm]]
            for k, sp in enumerate(backgrounds)
        ]
        bg_false = [b for b in bg_false if b[1]]
        res["background_false_threat"] = f"{len(bg_false)}/30"
        for cond in FIELD_CONDITIONS:
            first_ok = first_n = found = n_false = 0
            false_names: dict[str, int] = {}
            missed: list[str] = []
            for (name, _, _), sp in zip(draws, spectra[cond], strict=True):
                got = analyze(sp, "czt", library=use_lib).nuclides
                threats = [n for n in got if not n.is_norm]
                true = [n for n in got if name in (n.name, *n.ties)]
                found += bool(true)
                if not true:
                    missed.append(name)
                for n in threats:
                    if name not in (n.name, *n.ties):
                        n_false += 1
                        false_names[n.name] = false_names.get(n.name, 0) + 1
                if name in common:
                    first_n += 1
                    first_ok += bool(threats) and name in (threats[0].name, *threats[0].ties)
            row = {
                "true_found": f"{found}/{len(draws)}",
                "true_found_frac": round(found / len(draws), 3),
                "false_per_spectrum": round(n_false / len(draws), 3),
                "false_most": sorted(false_names.items(), key=lambda kv: -kv[1])[:8],
                "missed": sorted(set(missed)),
            }
            if cond == "bare":
                row["common_first"] = f"{first_ok}/{first_n}"
                row["common_first_frac"] = round(first_ok / first_n, 3)
            res[cond] = row
        out[label] = res
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeat", type=int, default=300, help="timed runs per measurement")
    ap.add_argument(
        "--id-sweep",
        nargs="+",
        metavar="DETECTOR",
        help="instead: identification sweeps (background false threats, source recall)",
    )
    ap.add_argument("--seed", type=int, default=11, help="seed of --id-sweep")
    ap.add_argument(
        "--as-files",
        action="store_true",
        help="--id-sweep as the CLI analyses files: no preset, resolution estimated",
    )
    ap.add_argument(
        "--shield-cm",
        type=float,
        default=0.0,
        help="--id-sweep with every source behind this much steel (cm)",
    )
    ap.add_argument(
        "--gr1-sweep",
        action="store_true",
        help="instead: the sweep through the emulator's physical GR1 response (CZT preset)",
    )
    ap.add_argument(
        "--field-sweep",
        action="store_true",
        help="instead: every nuclide through the GR1 response, bare and shielded",
    )
    ap.add_argument(
        "--incident-lines",
        metavar="RAW.json",
        help="--field-sweep incident lines from tools/build_line_library.py --raw-out",
    )
    ap.add_argument(
        "--compare-library",
        metavar="LINES.json",
        help="--field-sweep also identifying with this line table (reported as 'before')",
    )
    args = ap.parse_args()
    if args.field_sweep:
        sweep = field_sweep(args.seed, args.incident_lines, args.compare_library)
        print(json.dumps(sweep) if args.json else json.dumps(sweep, indent=2))
        return
    if args.gr1_sweep:
        sweep = gr1_sweep(args.seed)
        print(json.dumps(sweep) if args.json else json.dumps(sweep, indent=2))
        return
    if args.id_sweep:
        sweep = id_sweep(args.id_sweep, args.seed, args.as_files, args.shield_cm)
        print(json.dumps(sweep) if args.json else json.dumps(sweep, indent=2))
        return
    sp, preset = reference_czt_spectrum()
    cal, res, counts = sp.calibration, preset.resolution, sp.counts
    result = analyze(sp, preset)  # warm caches
    t_an, t_anchor = _interleaved_ms(
        lambda: analyze(sp, preset), lambda: _anchor_ops(counts), args.repeat
    )
    ms = statistics.median(t_an)
    anchor = statistics.median(t_anchor)
    c_an, c_anchor = _interleaved_ms(
        lambda: analyze(sp, preset), lambda: _anchor_ops(counts), args.repeat, time.thread_time
    )
    cpu_ms, cpu_anchor = statistics.median(c_an), statistics.median(c_anchor)
    # The stages as `analyze` runs them: the search plan and line tables cached per setup,
    # the cumulative counts shared by the fit and the identification.
    plan = band_plan_for(sp.n_channels, cal, res)
    floor = search_floor(counts, plan.fwhm_ch)
    e_min = max(20.0, float(cal.energy(float(floor))))

    def search():
        return search_channels(
            counts, plan.fwhm_ch, floor=search_floor(counts, plan.fwhm_ch), plan=plan
        )

    cand = search()
    cum = cumulative(counts)
    peaks = fit_peaks_cum(counts, cum, cand, cal, min_significance=3.5, free_width=False)
    stages = {
        "search_ms_p50": _median_ms(search, args.repeat),
        "fit_ms_p50": _median_ms(
            lambda: fit_peaks_cum(
                counts, cumulative(counts), cand, cal, min_significance=3.5, free_width=False
            ),
            args.repeat,
        ),
        "identify_ms_p50": _median_ms(
            lambda: identify(
                peaks, counts, cal, res, preset, energy_min_keV=e_min, cumulative_counts=cum
            ),
            args.repeat,
        ),
    }
    tracemalloc.start()
    analyze(sp, preset)
    _, peak_bytes = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out: dict[str, object] = {
        "n_channels": sp.n_channels,
        "analyze_ms_p50": round(ms, 3),
        "analyze_ms_min": round(min(t_an), 3),
        **{k: round(v, 3) for k, v in stages.items()},
        "peak_memory_MB": round(peak_bytes / 2**20, 3),
        "anchor_100ops_ms_p50": round(anchor, 4),
        "anchor_100ops_ms_min": round(min(t_anchor), 4),
        "ratio_analyze_to_anchor": round(ms / anchor, 2),
        "analyze_cpu_ms_p50": round(cpu_ms, 3),
        "anchor_100ops_cpu_ms_p50": round(cpu_anchor, 4),
        "ratio_analyze_to_anchor_cpu": round(cpu_ms / cpu_anchor, 2),
        "load_avg_1min": round(os.getloadavg()[0], 1),
        "n_peaks": len(result.peaks),
        "nuclides": [n.name for n in result.nuclides],
        "repeat": args.repeat,
    }
    out.update(memory(counts))
    fwhm_662_ch = float(res.fwhm_keV(661.7)) / 0.75
    bq = _becquerel_ms(counts, fwhm_662_ch, max(3, args.repeat // 100))
    out.update(bq)
    if "becquerel_find_peaks_ms_p50" in bq:
        out["ratio_becquerel_to_analyze"] = round(bq["becquerel_find_peaks_ms_p50"] / ms, 1)
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
