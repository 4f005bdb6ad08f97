"""`radswarm psd`: analyse or generate CLYC list-mode captures (raw eMorpho buffers).

    radswarm psd analyze CAPTURE [--kev-per-bin K] [--json]
    radswarm psd generate OUT [--gamma-cps G --neutron-cps N --fom F --duration-s T
                               --seed S --kev-per-bin K]
    radswarm psd record PORT OUT [--duration-s T]

Exit codes: 0 done, 1 device lost while recording, 2 bad arguments, a file that is
not a capture, or a device that cannot be opened.
"""

from __future__ import annotations

import argparse
import json
import math
import sys


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number: {text!r}")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0: {text!r}")
    return value


def _fraction(text: str) -> float:
    value = _positive(text)
    if value >= 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1): {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `psd analyze` and `psd generate`."""
    parser = subparsers.add_parser(
        "psd",
        help="CLYC pulse-shape discrimination on eMorpho list-mode captures",
        description="Analyse raw eMorpho list-mode captures (n/γ separation, FOM, rates) "
        "or generate captures from the CLYC emulator model.",
    )
    sub = parser.add_subparsers(dest="psd_verb", metavar="ACTION")
    sub.required = True

    an = sub.add_parser(
        "analyze",
        help="analyse a capture of raw 2048-byte list-mode buffers",
        description="Decode a capture, find the thermal-neutron peak, fit the n/γ PSD "
        "populations, report FOM, boundary, counts, rates and skipped corrupt data.",
    )
    an.add_argument("capture", help="file of concatenated 2048-byte list-mode buffers")
    an.add_argument(
        "--kev-per-bin",
        type=_positive,
        default=None,
        help="gain in keV per MCA bin (default: self-calibrate on the 3200 keVee n peak)",
    )
    an.add_argument(
        "--dead-time-ns",
        type=_non_negative,
        default=None,
        help="dead time per event for the live time (default 3000 ns)",
    )
    an.add_argument(
        "--window-frac",
        type=_fraction,
        default=None,
        help="half-width of the n/γ window around the neutron peak (default 0.15)",
    )
    an.add_argument("--json", action="store_true", help="print one JSON object")
    an.add_argument(
        "--spectrum", action="store_true", help="include the gamma spectrum counts in --json"
    )
    an.set_defaults(handler=_analyze)

    gen = sub.add_parser(
        "generate",
        help="write a capture from the emulator's CLYC model",
        description="Simulate gamma and thermal-neutron events (Poisson, 25 ns clock, "
        "dead time) and write them as raw list-mode buffers.",
    )
    gen.add_argument("out", help="output capture file (overwritten)")
    gen.add_argument("--gamma-cps", type=_non_negative, default=2000.0, help="default 2000")
    gen.add_argument("--neutron-cps", type=_non_negative, default=200.0, help="default 200")
    gen.add_argument("--fom", type=_positive, default=2.3, help="PSD figure of merit (2.3)")
    gen.add_argument("--duration-s", type=_positive, default=10.0, help="default 10 s")
    gen.add_argument("--seed", type=int, default=0, help="RNG seed (default 0)")
    gen.add_argument("--kev-per-bin", type=_positive, default=1.25, help="default 1.25")
    gen.add_argument("--json", action="store_true", help="print the truth as JSON")
    gen.set_defaults(handler=_generate)

    rec = sub.add_parser(
        "record",
        help="record raw list-mode buffers from an eMorpho tty",
        description="Start list mode on the eMorpho at PORT and write every buffer, "
        "exactly as read, to OUT (the capture format `psd analyze` reads).",
    )
    rec.add_argument("port", help="serial device, e.g. /dev/ttyUSB0")
    rec.add_argument("out", help="output capture file (overwritten)")
    rec.add_argument("--duration-s", type=_positive, default=10.0, help="default 10 s")
    rec.set_defaults(handler=_record)


def _analyze(args: argparse.Namespace) -> int:
    from services.sensor_clyc.analysis import analyze
    from services.sensor_clyc.recorder import CaptureError, open_capture
    from shared.devices.emorpho.psd import DEFAULT_WINDOW_FRAC
    from shared.devices.emorpho.timeline import DEFAULT_DEAD_TIME_NS

    try:
        cap = open_capture(args.capture)
    except CaptureError as exc:
        print(f"radswarm psd analyze: {exc}", file=sys.stderr)
        return 2
    dead = DEFAULT_DEAD_TIME_NS if args.dead_time_ns is None else args.dead_time_ns
    window = DEFAULT_WINDOW_FRAC if args.window_frac is None else args.window_frac
    try:
        result = analyze(
            cap.chunks,
            kev_per_bin=args.kev_per_bin,
            dead_time_ns=dead,
            window_frac=window,
            trailing_bytes=cap.trailing_bytes,
        )
    except OSError as exc:
        print(f"radswarm psd analyze: {args.capture}: read failed ({exc})", file=sys.stderr)
        return 2
    out = result.to_dict(include_spectrum=args.spectrum)
    out = {"capture": str(cap.path), **out}
    if args.json:
        print(json.dumps(out))
    else:
        print(_summary(out))
    return 0


def _fmt(value: object, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def _summary(o: dict) -> str:
    errs = ", ".join(f"{k} {v}" for k, v in o["error_counts"].items() if v) or "none"
    window = o["window_keVee"]
    lines = [
        f"capture      {o['capture']}: {o['buffers']} buffers, {o['events']} valid events",
        f"gammas       {o['gammas']}  ({_fmt(o['gamma_cps'], '.1f')} cps)",
        f"neutrons     {o['neutrons']}  ({_fmt(o['neutron_cps'], '.2f')} cps)",
        f"FOM          {_fmt(o['fom'], '.3f')} ± {_fmt(o['fom_unc'], '.3f')}  ({o['psd_status']})",
        f"boundary     R = {_fmt(o['psd_boundary'], '.4f')}  (tail/total)",
        f"n peak       {_fmt(o['neutron_peak_keVee'], '.1f')} keVee, "
        f"FWHM {_fmt(o['neutron_fwhm_keVee'], '.1f')} keVee",
        f"gain         {_fmt(o['kev_per_bin'], '.5f')} keV/bin ({o['gain_source']})",
        "window       " + (f"{window[0]:.0f}–{window[1]:.0f} keVee" if window else "n/a"),
        f"time         {o['duration_s']:.3f} s real, {o['live_time_s']:.3f} s live"
        + (
            "  (rate too low to resolve clock rollovers: lower bound)"
            if o["timeline_ambiguous"]
            else ""
        ),
        f"errors       {o['errors']} skipped ({errs})",
    ]
    return "\n".join(lines)


def _generate(args: argparse.Namespace) -> int:
    from services.sim.emulators.emorpho.capture import generate_capture
    from services.sim.emulators.emorpho.model import ClycModel

    model = ClycModel(kev_per_bin=args.kev_per_bin, fom=args.fom)
    data, truth = generate_capture(
        model, args.duration_s, args.gamma_cps, args.neutron_cps, seed=args.seed
    )
    try:
        with open(args.out, "wb") as f:
            f.write(data)
    except OSError as exc:
        print(f"radswarm psd generate: {args.out}: cannot write ({exc})", file=sys.stderr)
        return 2
    summary = {
        "out": args.out,
        "buffers": truth.buffers,
        "events": truth.events,
        "gammas": truth.gammas,
        "neutrons": truth.neutrons,
        "duration_s": truth.duration_s,
        "fom": args.fom,
        "kev_per_bin": args.kev_per_bin,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"wrote {args.out}: {truth.buffers} buffers, {truth.events} events "
            f"({truth.gammas} γ, {truth.neutrons} n) over {truth.duration_s:g} s"
        )
    return 0


def _record(args: argparse.Namespace) -> int:
    import time

    from services.sensor_clyc.driver import DeviceGone, EmorphoDriver, EmorphoError
    from services.sensor_clyc.recorder import ListModeRecorder

    try:
        recorder = ListModeRecorder(args.out)
    except OSError as exc:
        print(f"radswarm psd record: {args.out}: cannot write ({exc})", file=sys.stderr)
        return 2
    driver = EmorphoDriver(args.port, recorder=recorder)
    with recorder:
        try:
            driver.open()
        except DeviceGone as exc:
            print(f"radswarm psd record: {exc}", file=sys.stderr)
            return 2
        try:
            info = driver.read_info()
            driver.start_list_mode()
            deadline = time.monotonic() + args.duration_s
            while (left := deadline - time.monotonic()) > 0:
                driver.read_buffer(timeout_s=min(left, 0.5))
            driver.stop_list_mode()
        except EmorphoError as exc:
            print(
                f"radswarm psd record: {exc}; kept {recorder.buffers} buffers in {args.out}",
                file=sys.stderr,
            )
            return 1
        finally:
            driver.close()
    print(f"recorded {recorder.buffers} buffers from {info.serial} to {args.out}")
    return 0
