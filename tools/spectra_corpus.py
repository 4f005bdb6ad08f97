"""Dump every analysis result of a fixed spectrum corpus to JSON, and diff two dumps.

A refactor of `shared.spectra` that claims identical results is checked by dumping the
corpus before and after and diffing the dumps:

    python tools/spectra_corpus.py dump /tmp/before.json
    python tools/spectra_corpus.py dump /tmp/after.json
    python tools/spectra_corpus.py diff /tmp/before.json /tmp/after.json

The corpus: the real files in `../shared/data/spectra` (relative to the repository root)
analysed with the file's own detector kind and with the czt, nai, csi and hpge presets; the
benchmark spectrum with its preset and without one; and every spectrum of the benchmark's
identification sweeps (`bench/spectra.py --id-sweep czt clyc nai csi` at seeds 11, 5 and 23,
`--as-files`, `--shield-cm 2`, and `--gr1-sweep --seed 1`). Each entry holds the CLI JSON
(`Analysis.to_dict()`) and the unrounded values behind it: every fitted peak field and every
nuclide's confidence, lines and peaks, floats written exactly (JSON floats round-trip).
`diff` prints each differing entry and field and exits 1 when there is any difference.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import sys
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO.parent / "shared" / "data" / "spectra"
FILE_PRESETS = (None, "czt", "nai", "csi", "hpge")
SWEEP_DETECTORS = ["czt", "clyc", "nai", "csi"]
SWEEP_SEEDS = (11, 5, 23)
GR1_SEED = 1


def _bench():
    """`bench/spectra.py` as a module (bench/ is a directory of scripts, not a package)."""
    spec = importlib.util.spec_from_file_location("bench_spectra", REPO / "bench" / "spectra.py")
    if spec is None or spec.loader is None:
        raise SystemExit(f"{REPO / 'bench' / 'spectra.py'}: cannot load")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _entry(analysis) -> dict[str, object]:
    """The CLI JSON of one analysis and the unrounded values behind it."""
    return {
        "cli": analysis.to_dict(),
        "peaks_raw": [dataclasses.asdict(p) for p in analysis.peaks],
        "nuclides_raw": [
            {
                "name": n.name,
                "confidence": n.confidence,
                "lines_keV": list(n.lines_keV),
                "peaks_keV": list(n.peaks_keV),
            }
            for n in analysis.nuclides
        ],
    }


def _recorder(out: dict[str, object], prefix: str) -> Callable:
    """An ``analyze`` that records each result under ``prefix`` and a running number."""
    from shared.spectra import analyze

    count = [0]

    def record(spectrum, detector=None, **kwargs):
        result = analyze(spectrum, detector, **kwargs)
        out[f"{prefix}#{count[0]}"] = _entry(result)
        count[0] += 1
        return result

    return record


def dump_corpus(data_dir: Path = DATA_DIR) -> dict[str, object]:
    """Every entry of the corpus, by a name that says where the spectrum came from."""
    from shared.spectra import analyze, read_spectrum
    from shared.spectra.synthetic import reference_czt_spectrum

    out: dict[str, object] = {}
    try:
        files = sorted(p for p in data_dir.iterdir() if p.suffix.lower() in (".n42", ".spe"))
    except OSError as e:
        raise SystemExit(f"{data_dir}: {e}") from e
    if not files:
        raise SystemExit(f"{data_dir}: no spectra")
    for path in files:
        spectrum = read_spectrum(path)
        for det in FILE_PRESETS:
            out[f"file {path.name} {det or 'auto'}"] = _entry(analyze(spectrum, det))
    sp, preset = reference_czt_spectrum()
    out["bench preset"] = _entry(analyze(sp, preset))
    out["bench auto"] = _entry(analyze(sp))
    bench = _bench()
    for seed in SWEEP_SEEDS:
        fn = _recorder(out, f"id-sweep seed {seed}")
        bench.id_sweep(SWEEP_DETECTORS, seed, analyze_fn=fn)
    bench.id_sweep(SWEEP_DETECTORS, 11, as_files=True, analyze_fn=_recorder(out, "as-files"))
    bench.id_sweep(SWEEP_DETECTORS, 11, shield_cm=2.0, analyze_fn=_recorder(out, "shield 2 cm"))
    bench.gr1_sweep(GR1_SEED, analyze_fn=_recorder(out, f"gr1 seed {GR1_SEED}"))
    return out


def _diff_values(a: object, b: object, where: str, out: list[str]) -> None:
    """Append a line to ``out`` for each leaf where ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'second' if k not in a else 'first'}")
            else:
                _diff_values(a[k], b[k], f"{where}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{where}: {len(a)} vs {len(b)} items: {a!r} vs {b!r}")
            return
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff_values(x, y, f"{where}[{i}]", out)
    elif a != b or type(a) is not type(b):
        out.append(f"{where}: {a!r} vs {b!r}")


def diff_dumps(a: dict[str, object], b: dict[str, object]) -> list[str]:
    """One line per differing leaf of two dumps (entries compared by name)."""
    out: list[str] = []
    _diff_values(a, b, "", out)
    return out


def _read(path: str) -> dict[str, object]:
    try:
        with open(path, encoding="utf-8") as f:
            got = json.load(f)
    except (OSError, ValueError) as e:
        raise SystemExit(f"{path}: {e}") from e
    if not isinstance(got, dict):
        raise SystemExit(f"{path}: not a corpus dump (a JSON object by entry name)")
    return got


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump", help="analyse the corpus, write the results as JSON")
    d.add_argument("out", help="JSON file to write")
    d.add_argument(
        "--data", type=Path, default=DATA_DIR, help=f"directory of real spectra ({DATA_DIR})"
    )
    c = sub.add_parser("diff", help="compare two dumps; exit 1 on any difference")
    c.add_argument("a")
    c.add_argument("b")
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        corpus = dump_corpus(args.data)
        Path(args.out).write_text(json.dumps(corpus, sort_keys=True), encoding="utf-8")
        print(json.dumps({"entries": len(corpus), "out": args.out}))
        return 0
    lines = diff_dumps(_read(args.a), _read(args.b))
    for line in lines:
        print(line)
    print(json.dumps({"differences": len(lines)}))
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
