"""`radswarm spectrum analyze PATH...`: peaks and nuclides of spectrum files, one JSON line each.

Each file is isolated: a file that cannot be read, or whose analysis fails in any way (an
unexpected exception or running out of memory included), gives one error line for that file
and the others are still analysed; the exit code is 1 if any file failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "spectrum", help="gamma spectrum tools", description="Gamma spectrum tools."
    )
    verbs = parser.add_subparsers(dest="spectrum_verb", metavar="ACTION")
    verbs.required = True
    an = verbs.add_parser(
        "analyze",
        help="find peaks and identify nuclides in N42/SPE/CSV spectrum files",
        description="Find, fit and identify peaks in N42-2012/N42-2006/IAEA SPE/CSV files.",
    )
    an.add_argument("paths", nargs="+", metavar="PATH", help="spectrum files")
    an.add_argument("--json", action="store_true", help="one JSON object per file per line")
    an.add_argument(
        "--fwhm-662", type=_positive, metavar="KEV", help="FWHM at 662 keV (overrides all else)"
    )
    an.add_argument(
        "--detector",
        metavar="PRESET",
        help="detector preset: czt, clyc, nai, csi, labr3, hpge (default: from the file)",
    )
    an.set_defaults(handler=_analyze)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of keV: {text!r}")
    return v


def _analyze(args: argparse.Namespace) -> int:
    from shared.spectra import PRESETS, SpectrumFileError, analyze, read_spectrum

    if args.detector is not None and args.detector.lower() not in PRESETS:
        print(
            f"radswarm spectrum analyze: unknown --detector {args.detector!r}; "
            f"known: {', '.join(sorted(PRESETS))}",
            file=sys.stderr,
        )
        return 2
    failed = 0
    for path in args.paths:
        try:
            spectrum = read_spectrum(path)
            result = {
                "path": path,
                **analyze(spectrum, args.detector, fwhm_662_keV=args.fwhm_662).to_dict(),
            }
        except (SpectrumFileError, ValueError) as exc:
            failed += 1
            result = {"path": path, "error": str(exc)}
        except MemoryError:
            failed += 1
            result = {"path": path, "error": f"{path}: out of memory analysing the spectrum"}
        except Exception as exc:  # one bad file must not stop the batch: reported, not hidden
            failed += 1
            why = f"{path}: analysis failed: {type(exc).__name__}: {exc}"
            result = {"path": path, "error": why}
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            _print_table(result)
    return 1 if failed else 0


def _print_table(r: dict) -> None:
    print(f"== {r['path']}")
    if "error" in r:
        print(f"   error: {r['error']}")
        return
    print(
        f"   live time {r['live_time_s']:.1f} s, detector {r['detector']}, "
        f"FWHM(662) {r['fwhm_662_keV']:.2f} keV ({r['resolution_source']}), "
        f"calibration {r['calibration_source']}"
    )
    print(
        f"   {'energy keV':>10} {'FWHM keV':>9} {'net area':>10} {'± unc':>8} {'signif':>7}  label"
    )
    for p in r["peaks"]:
        print(
            f"   {p['energy_keV']:10.2f} {p['fwhm_keV']:9.2f} {p['net_area']:10.1f} "
            f"{p['net_area_unc']:8.1f} {p['significance']:7.1f}  {p.get('label', '')}"
        )
    if not r["nuclides"]:
        print("   nuclides: none")
    for n in r["nuclides"]:
        tag = " (NORM)" if n["norm"] else ""
        if n["group"]:
            tag += f" ({n['group']})"
        if n["ties"]:
            tag += f" (or {', '.join(n['ties'])}: same peaks)"
        lines = ", ".join(f"{e:g}" for e in n["lines_keV"])
        print(f"   {n['name']:<8} confidence {n['confidence']:.2f}{tag}  lines {lines}")
