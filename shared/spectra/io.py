"""Spectrum files: read N42-2012, N42-2006, IAEA SPE and two-column CSV; write N42-2012.

XML is parsed with defusedxml (pure Python over the standard library's expat, so it runs on
the drones' aarch64 boards where SpecUtils has no wheel): any DOCTYPE, entity declaration or
external reference is refused wherever it sits in the document and in whatever encoding the
document declares (UTF-16 included), so no entity expansion or external fetch can happen.
Every reader validates and raises ``SpectrumFileError`` naming the file and what is wrong;
nothing else escapes for malformed input. An energy calibration must give finite, increasing
channel edges below ``MAX_ENERGY_KEV`` over the spectrum's channels. N42 files with several
gamma spectra (portal panels, several detectors) are summed after rebinning onto the first
spectrum's calibration.
"""

from __future__ import annotations

import math
import re
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import defusedxml.ElementTree as SafeET
import numpy as np
from defusedxml import DefusedXmlException

from shared.spectra.model import EnergyCalibration, ResolutionModel, Spectrum

__all__ = [
    "GeoPosition",
    "SpectrumFileError",
    "calibration_problem",
    "read_spectrum",
    "write_n42",
]

MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_CHANNELS = 1 << 17
MAX_ENERGY_KEV = 1e5
"""Highest channel-edge energy accepted (100 MeV: far above any gamma line)."""
_XML_BOMS = (b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff")
N42_2012_NS = "http://physics.nist.gov/N42/2011/N42"
_DURATION = re.compile(
    r"^\s*-?P(?:(\d+(?:\.\d+)?)D)?(?:T(?:(\d+(?:\.\d+)?)H)?(?:(\d+(?:\.\d+)?)M)?(?:(\d+(?:\.\d+)?)S)?)?\s*$"
)


class SpectrumFileError(ValueError):
    """A spectrum file could not be read; the message names the file and the problem."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


@dataclass(frozen=True)
class GeoPosition:
    """WGS-84 position for the N42 writer."""

    latitude_deg: float
    longitude_deg: float
    elevation_m: float | None = None


# ---------------------------------------------------------------- helpers


def _duration_s(text: str | None, what: str) -> float:
    if text is None:
        raise ValueError(f"missing {what}")
    m = _DURATION.match(text)
    if not m:
        raise ValueError(f"{what} {text!r} is not an ISO 8601 duration")
    d, h, mi, s = (float(g) if g else 0.0 for g in m.groups())
    return d * 86400 + h * 3600 + mi * 60 + s


def _start_ns(text: str | None) -> int | None:
    if not text:
        return None
    t = text.strip()
    try:
        dt = datetime.fromisoformat(t.replace("Z", "+00:00"))
    except ValueError:
        return None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return _to_ns(dt)


def _to_ns(dt: datetime) -> int:
    """Exact integer nanoseconds since the epoch (no float rounding)."""
    d = dt - datetime(1970, 1, 1, tzinfo=UTC)
    return (d.days * 86400 + d.seconds) * 1_000_000_000 + d.microseconds * 1000


def _floats(text: str | None, what: str) -> np.ndarray:
    if text is None or not text.strip():
        raise ValueError(f"empty {what}")
    try:
        vals = np.array([float(v) for v in text.replace(",", " ").split()])
    except ValueError:
        raise ValueError(f"{what} holds a non-number") from None
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"{what} holds a non-finite number")
    return vals


def _channel_data(text: str | None, compression: str | None) -> np.ndarray:
    vals = _floats(text, "ChannelData")
    if compression and compression.lower() == "countedzeroes":
        out: list[float] = []
        i = 0
        while i < vals.size:
            if vals[i] == 0.0:
                if i + 1 >= vals.size:
                    raise ValueError("CountedZeroes data ends after a zero")
                k = int(vals[i + 1])
                if k < 0 or k > MAX_CHANNELS or len(out) + k > MAX_CHANNELS:
                    raise ValueError(f"CountedZeroes run of {k} zeros is out of range")
                out.extend([0.0] * k)
                i += 2
            else:
                out.append(float(vals[i]))
                i += 1
        vals = np.array(out)
    if vals.size > MAX_CHANNELS:
        raise ValueError(f"{vals.size} channels is more than {MAX_CHANNELS}")
    if np.any(vals < 0):
        raise ValueError("negative counts")
    return vals


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    for c in el:
        if _local(c.tag) == name:
            return c
    return None


def _text(el: ET.Element | None, name: str) -> str | None:
    if el is None:
        return None
    c = _child(el, name)
    return c.text if c is not None else None


def _rebin(counts: np.ndarray, src: EnergyCalibration, dst_edges: np.ndarray) -> np.ndarray:
    """Counts redistributed onto ``dst_edges`` assuming uniform density within a channel."""
    src_edges = src.edges_keV(counts.size)
    cum = np.concatenate(([0.0], np.cumsum(counts)))
    return np.diff(np.interp(dst_edges, src_edges, cum))


def _sum_spectra(parts: list[tuple[np.ndarray, EnergyCalibration | None]]):
    """Sum spectra; rebin onto the first calibration when calibrations differ."""
    base_counts, base_cal = parts[0]
    total = base_counts.astype(float).copy()
    for counts, cal in parts[1:]:
        if counts.size != base_counts.size and (cal is None or base_cal is None):
            raise ValueError("spectra of different lengths without calibrations cannot be summed")
        if cal is None or base_cal is None or cal == base_cal:
            if counts.size != total.size:
                raise ValueError("spectra of different lengths share a calibration")
            total += counts
        else:
            total += _rebin(counts, cal, base_cal.edges_keV(total.size))
    return total, base_cal


def _kind_from_text(text: str) -> str | None:
    low = text.lower()
    for word, kind in (
        ("hpge", "HPGe"),
        ("czt", "CZT"),
        ("csi", "CsI"),
        ("nai", "NaI"),
        ("labr", "LaBr3"),
        ("clyc", "CLYC"),
    ):
        if word in low:
            return kind
    return None


# ---------------------------------------------------------------- N42


def _parse_xml(path: Path, data: bytes) -> ET.Element:
    try:
        return _safe_fromstring(data)
    except ET.ParseError as exc:
        fixed = _declare_prefixes(data) if "unbound prefix" in str(exc) else None
        if fixed is None:
            raise SpectrumFileError(path, f"not well-formed XML ({exc})") from None
    except (DefusedXmlException, LookupError) as exc:
        raise SpectrumFileError(path, _xml_refusal(exc)) from None
    try:
        return _safe_fromstring(fixed)
    except ET.ParseError as exc:
        raise SpectrumFileError(path, f"not well-formed XML ({exc})") from None
    except (DefusedXmlException, LookupError) as exc:
        raise SpectrumFileError(path, _xml_refusal(exc)) from None


def _safe_fromstring(data: bytes) -> ET.Element:
    """defusedxml with DTDs forbidden too: N42 has no DTD, so any DOCTYPE is an attack."""
    return SafeET.fromstring(data, forbid_dtd=True, forbid_entities=True, forbid_external=True)


def _xml_refusal(exc: Exception) -> str:
    if isinstance(exc, LookupError):  # <?xml encoding="..."?> names an encoding Python lacks
        return f"XML declares an unknown encoding ({exc})"
    return f"XML with DOCTYPE/ENTITY declarations is refused ({type(exc).__name__})"


def _declare_prefixes(data: bytes) -> bytes | None:
    """Declare namespace prefixes a writer used without declaring (InterSpec's ``DHS:``).

    Such files are common in the field and SpecUtils reads them; the prefixed elements are
    vendor extensions we ignore anyway, so binding them to a placeholder URI is harmless.
    """
    used = set(re.findall(rb"</?([A-Za-z_][\w.-]*):[A-Za-z_]", data))
    declared = set(re.findall(rb"xmlns:([A-Za-z_][\w.-]*)\s*=", data))
    missing = sorted(used - declared - {b"xml"})
    m = re.search(rb"<(?!\?)(?!!)[A-Za-z_][\w.:-]*", data)
    if not missing or m is None:
        return None
    decl = b"".join(b' xmlns:%s="urn:radswarm:undeclared:%s"' % (p, p) for p in missing)
    return data[: m.end()] + decl + data[m.end() :]


def _read_n42_2012(root: ET.Element) -> Spectrum:
    cals: dict[str, EnergyCalibration] = {}
    for ec in _children(root, "EnergyCalibration"):
        coeffs = _text(ec, "CoefficientValues")
        if coeffs is not None:
            vals = _floats(coeffs, "EnergyCalibration/CoefficientValues")
            pairs: tuple[tuple[float, float], ...] = ()
            dev_e, dev_d = _text(ec, "EnergyValues"), _text(ec, "EnergyDeviationValues")
            if dev_e is not None and dev_d is not None:
                e = _floats(dev_e, "EnergyCalibration/EnergyValues")
                d = _floats(dev_d, "EnergyCalibration/EnergyDeviationValues")
                if e.size != d.size:
                    raise ValueError("EnergyValues and EnergyDeviationValues differ in length")
                pairs = tuple(zip(e.tolist(), d.tolist(), strict=True))
            cals[ec.get("id", "")] = EnergyCalibration(tuple(vals), pairs)
    res = None
    for fc in _children(root, "FWHMCalibration"):
        e = _floats(_text(fc, "EnergyValues"), "FWHMCalibration/EnergyValues")
        f = _floats(_text(fc, "FWHMValues"), "FWHMCalibration/FWHMValues")
        if e.size == f.size and e.size in (1, 2) and np.all(e > 0) and np.all(f > 0):
            res = ResolutionModel.from_points(e, f)
    kinds = [_text(d, "RadDetectorKindCode") for d in _children(root, "RadDetectorInformation")]
    meas = _children(root, "RadMeasurement")
    if not meas:
        raise ValueError("no RadMeasurement element")
    fg = [m for m in meas if (_text(m, "MeasurementClassCode") or "").strip() == "Foreground"]
    chosen = fg or meas
    parts, live, real, start = [], 0.0, 0.0, None
    for m in chosen:
        spectra = _children(m, "Spectrum")
        if not spectra:
            continue
        real += _duration_s(_text(m, "RealTimeDuration"), "RealTimeDuration")
        start = start if start is not None else _start_ns(_text(m, "StartDateTime"))
        live_m = []
        for sp in spectra:
            cd = _child(sp, "ChannelData")
            if cd is None:
                raise ValueError("Spectrum without ChannelData")
            counts = _channel_data(cd.text, cd.get("compressionCode"))
            cal = cals.get(sp.get("energyCalibrationReference", ""))
            parts.append((counts, cal))
            live_m.append(_duration_s(_text(sp, "LiveTimeDuration"), "LiveTimeDuration"))
        live += float(np.mean(live_m))  # panels count in parallel: live time is per panel
    if not parts:
        raise ValueError("no Spectrum with ChannelData")
    counts, cal = _sum_spectra(parts)
    title = " ".join((_text(s, "Remark") or "") for m in chosen for s in _children(m, "Spectrum"))
    kind = next((k for k in kinds if k), None) or _kind_from_text(title)
    return Spectrum(counts, live, max(real, live), start, cal, res, kind, title.strip())


def _read_n42_2006(root: ET.Element) -> Spectrum:
    spectra = [el for el in root.iter() if _local(el.tag) == "Spectrum"]
    if not spectra:
        raise ValueError("no Spectrum element")
    parts, lives, reals, kinds = [], [], [], []
    start = None
    for el in root.iter():
        if _local(el.tag) == "StartTime" and start is None:
            start = _start_ns(el.text)
    for sp in spectra:
        cd = _child(sp, "ChannelData")
        if cd is None:
            continue
        counts = _channel_data(cd.text, cd.get("Compression"))
        cal = None
        for c in _children(sp, "Calibration"):
            if (c.get("Type") or "").lower() == "energy":
                eq = _child(c, "Equation")
                coeffs = _text(eq, "Coefficients") if eq is not None else None
                if coeffs is not None:
                    cal = EnergyCalibration(tuple(_floats(coeffs, "Calibration/Coefficients")))
        parts.append((counts, cal))
        lives.append(_duration_s(_text(sp, "LiveTime"), "LiveTime"))
        reals.append(_duration_s(_text(sp, "RealTime") or _text(sp, "LiveTime"), "RealTime"))
        kinds.append(_text(sp, "DetectorType") or "")
    if not parts:
        raise ValueError("no Spectrum with ChannelData")
    counts, cal = _sum_spectra(parts)
    kind = _kind_from_text(" ".join(kinds))
    return Spectrum(counts, float(np.mean(lives)), float(np.mean(reals)), start, cal, None, kind)


# ---------------------------------------------------------------- SPE and CSV


def _read_spe(text: str) -> Spectrum:
    sections: dict[str, list[str]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("$"):
            current = line.rstrip(":").upper()
            sections[current] = []
        elif current is not None:
            sections[current].append(line)
    if "$DATA" not in sections:
        raise ValueError("no $DATA section")
    body = [v for ln in sections["$DATA"] for v in ln.split()]
    if len(body) < 2:
        raise ValueError("$DATA has no channel range")
    try:
        first, last = int(body[0]), int(body[1])
    except ValueError:
        raise ValueError("$DATA channel range is not two integers") from None
    n = last - first + 1
    if not 16 <= n <= MAX_CHANNELS:
        raise ValueError(f"$DATA channel range {first}..{last} is out of bounds")
    counts = _floats(" ".join(body[2:]), "$DATA counts")
    if counts.size != n:
        raise ValueError(f"$DATA declares {n} channels but holds {counts.size}")
    if np.any(counts < 0):
        raise ValueError("negative counts")
    live = real = 0.0
    if "$MEAS_TIM" in sections:
        t = _floats(" ".join(sections["$MEAS_TIM"]), "$MEAS_TIM")
        live, real = float(t[0]), float(t[-1])
    cal = None
    if "$MCA_CAL" in sections and len(sections["$MCA_CAL"]) >= 2:
        coeffs = _floats(sections["$MCA_CAL"][1].split("keV")[0], "$MCA_CAL")
        cal = EnergyCalibration(tuple(coeffs))
    elif "$ENER_FIT" in sections:
        coeffs = _floats(" ".join(sections["$ENER_FIT"]), "$ENER_FIT")
        if coeffs.size >= 2 and coeffs[1] > 0:
            cal = EnergyCalibration(tuple(coeffs))
    start = None
    if sections.get("$DATE_MEA"):
        try:
            dt = datetime.strptime(sections["$DATE_MEA"][0], "%m/%d/%Y %H:%M:%S")
            start = _to_ns(dt.replace(tzinfo=UTC))
        except ValueError:
            start = None
    title = " ".join(sections.get("$SPEC_ID", []))
    return Spectrum(counts, live, max(real, live), start, cal, None, _kind_from_text(title), title)


def _read_csv(text: str) -> Spectrum:
    rows = []
    for i, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in re.split(r"[,;\t ]+", line) if c.strip()]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            if not rows:
                continue  # a header line
            raise ValueError(f"line {i}: not numbers: {line[:60]!r}") from None
        if len(vals) not in (1, 2):
            raise ValueError(
                f"line {i}: expected 'channel_or_energy,counts', got {len(vals)} cells"
            )
        rows.append(vals if len(vals) == 2 else [float(len(rows)), vals[0]])
    if len(rows) < 16:
        raise ValueError(f"only {len(rows)} data rows (need at least 16)")
    arr = np.array(rows)
    x, counts = arr[:, 0], arr[:, 1]
    if not np.all(np.isfinite(arr)) or np.any(counts < 0):
        raise ValueError("counts must be finite and non-negative")
    if np.all(np.diff(x) <= 0):
        raise ValueError("first column must increase")
    idx = np.arange(x.size)
    if np.allclose(x, idx + x[0]) and float(x[0]).is_integer() and x[0] in (0.0, 1.0):
        return Spectrum(counts, 0.0, 0.0)
    if np.any(np.diff(x) <= 0):
        raise ValueError("energy column must increase strictly")
    # Energies are channel centres: fit E(i + 0.5) with a quadratic.
    coeffs = np.polynomial.polynomial.polyfit(idx + 0.5, x, 2)
    return Spectrum(counts, 0.0, 0.0, calibration=EnergyCalibration(tuple(coeffs)))


# ---------------------------------------------------------------- public


def read_spectrum(path: str | Path) -> Spectrum:
    """Read a spectrum file (format from its content, then its suffix)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise SpectrumFileError(p, f"file is {size} bytes, more than {MAX_FILE_BYTES}")
        data = p.read_bytes()
    except OSError as exc:
        raise SpectrumFileError(p, f"cannot read ({exc.strerror or exc})") from None
    if not data.strip():
        raise SpectrumFileError(p, "file is empty")
    try:
        if data.lstrip()[:1] == b"<" or data.startswith(_XML_BOMS):
            root = _parse_xml(p, data)
            tag = _local(root.tag)
            if tag == "RadInstrumentData":
                return _checked(_read_n42_2012(root))
            if tag in ("N42InstrumentData", "Measurement"):
                return _checked(_read_n42_2006(root))
            raise ValueError(f"XML root <{tag}> is not N42 (RadInstrumentData/N42InstrumentData)")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            text = data.decode("latin-1")
        if "\x00" in text:
            raise ValueError("binary file (not N42, SPE or CSV)")
        if text.lstrip().startswith("$"):
            return _checked(_read_spe(text))
        if p.suffix.lower() in (".csv", ".txt", ".tsv") or re.match(
            r"^[\s\w#,;.\-+]*$", text[:200]
        ):
            return _checked(_read_csv(text))
        raise ValueError("unknown format (expected N42 XML, IAEA SPE or two-column CSV)")
    except SpectrumFileError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        raise SpectrumFileError(p, str(exc)) from None


def calibration_problem(cal: EnergyCalibration, n_channels: int) -> str | None:
    """Why a calibration is unusable over `n_channels` (None: it is fine): channel edges that
    overflow, run backwards or leave the gamma range (`0 1e300 1e300` is finite as
    coefficients but not as energies) would make the analysis fail deep inside with an
    OverflowError or give a meaningless result. Readers and writers check it alike."""
    with np.errstate(over="ignore", invalid="ignore"):
        edges = cal.edges_keV(n_channels)
    if not np.all(np.isfinite(edges)):
        return f"energy calibration {cal.coeffs} overflows over the channels"
    if not np.all(np.diff(edges) > 0):
        return f"energy calibration {cal.coeffs} does not increase over the channels"
    if edges[-1] > MAX_ENERGY_KEV:
        return (
            f"energy calibration {cal.coeffs} reaches {edges[-1]:.3g} keV, "
            f"above {MAX_ENERGY_KEV:g} keV"
        )
    return None


def _checked(spectrum: Spectrum) -> Spectrum:
    """The spectrum, if its calibration is usable (`calibration_problem`)."""
    cal = spectrum.calibration
    problem = None if cal is None else calibration_problem(cal, spectrum.n_channels)
    if problem is not None:
        raise ValueError(problem)
    return spectrum


def _iso_duration(seconds: float) -> str:
    return f"PT{seconds:.6f}S"


def write_n42(path: str | Path, spectrum: Spectrum, position: GeoPosition | None = None) -> None:
    """Write ``spectrum`` as an N42-2012 (ANSI N42.42-2011) document.

    Holds the counts, live and real time, start time, the energy calibration, the FWHM
    calibration (at 122 keV and 662 keV when a resolution model is known) and, when given,
    the GPS position in RadInstrumentState/StateVector/GeographicPoint.
    """
    ns = N42_2012_NS
    q = lambda t: f"{{{ns}}}{t}"  # noqa: E731
    ET.register_namespace("", ns)
    root = ET.Element(q("RadInstrumentData"), {"n42DocUUID": _uuid_for(spectrum)})
    ET.SubElement(root, q("RadInstrumentDataCreatorName")).text = "radswarm"
    info = ET.SubElement(root, q("RadInstrumentInformation"), {"id": "RadInstrumentInformation-1"})
    ET.SubElement(info, q("RadInstrumentManufacturerName")).text = spectrum.meta.get(
        "manufacturer", "unknown"
    )
    ET.SubElement(info, q("RadInstrumentModelName")).text = spectrum.meta.get("model", "unknown")
    ET.SubElement(
        info, q("RadInstrumentClassCode")
    ).text = "Spectroscopic Personal Radiation Detector"
    det = ET.SubElement(root, q("RadDetectorInformation"), {"id": "RadDetectorInformation-1"})
    ET.SubElement(det, q("RadDetectorCategoryCode")).text = "Gamma"
    ET.SubElement(det, q("RadDetectorKindCode")).text = spectrum.detector_kind or "Other"
    if spectrum.calibration is not None:
        ec = ET.SubElement(root, q("EnergyCalibration"), {"id": "EnergyCalibration-1"})
        ET.SubElement(ec, q("CoefficientValues")).text = " ".join(
            f"{c:.9g}" for c in spectrum.calibration.coeffs
        )
        if spectrum.calibration.deviation_pairs:
            e, d = zip(*spectrum.calibration.deviation_pairs, strict=True)
            ET.SubElement(ec, q("EnergyValues")).text = " ".join(f"{v:.9g}" for v in e)
            ET.SubElement(ec, q("EnergyDeviationValues")).text = " ".join(f"{v:.9g}" for v in d)
    if spectrum.resolution is not None:
        fc = ET.SubElement(root, q("FWHMCalibration"), {"id": "FWHMCalibration-1"})
        e = np.array([122.06, 661.66])
        ET.SubElement(fc, q("EnergyValues")).text = " ".join(f"{v:.6g}" for v in e)
        ET.SubElement(fc, q("FWHMValues")).text = " ".join(
            f"{v:.9g}" for v in spectrum.resolution.fwhm_keV(e)
        )
    meas = ET.SubElement(root, q("RadMeasurement"), {"id": "RadMeasurement-1"})
    ET.SubElement(meas, q("MeasurementClassCode")).text = "Foreground"
    start = spectrum.start_t_ns or 0
    dt = datetime.fromtimestamp(start / 1e9, tz=UTC)
    ET.SubElement(meas, q("StartDateTime")).text = dt.isoformat(timespec="milliseconds").replace(
        "+00:00", "Z"
    )
    ET.SubElement(meas, q("RealTimeDuration")).text = _iso_duration(spectrum.real_time_s)
    attrs = {"id": "Spectrum-1", "radDetectorInformationReference": "RadDetectorInformation-1"}
    if spectrum.calibration is not None:
        attrs["energyCalibrationReference"] = "EnergyCalibration-1"
    if spectrum.resolution is not None:
        attrs["FWHMCalibrationReference"] = "FWHMCalibration-1"
    sp = ET.SubElement(meas, q("Spectrum"), attrs)
    ET.SubElement(sp, q("LiveTimeDuration")).text = _iso_duration(spectrum.live_time_s)
    counts = spectrum.counts
    as_int = np.all(counts == np.rint(counts))
    ET.SubElement(sp, q("ChannelData")).text = " ".join(
        str(int(c)) if as_int else f"{c:.6g}" for c in counts
    )
    if position is not None:
        if not (math.isfinite(position.latitude_deg) and abs(position.latitude_deg) <= 90):
            raise ValueError(f"latitude out of range: {position.latitude_deg}")
        if not (math.isfinite(position.longitude_deg) and abs(position.longitude_deg) <= 180):
            raise ValueError(f"longitude out of range: {position.longitude_deg}")
        state = ET.SubElement(
            meas,
            q("RadInstrumentState"),
            {"radInstrumentInformationReference": "RadInstrumentInformation-1"},
        )
        vec = ET.SubElement(state, q("StateVector"))
        geo = ET.SubElement(vec, q("GeographicPoint"))
        ET.SubElement(geo, q("LatitudeValue")).text = f"{position.latitude_deg:.8f}"
        ET.SubElement(geo, q("LongitudeValue")).text = f"{position.longitude_deg:.8f}"
        if position.elevation_m is not None:
            ET.SubElement(geo, q("ElevationValue")).text = f"{position.elevation_m:.3f}"
    ET.indent(root)
    Path(path).write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True))


def _uuid_for(spectrum: Spectrum) -> str:
    """A deterministic UUID (v5) from the content, so equal spectra give equal documents."""
    digest = ":".join(
        str(v)
        for v in (
            spectrum.start_t_ns,
            spectrum.live_time_s,
            spectrum.counts.sum(),
            spectrum.n_channels,
        )
    )
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "radswarm:" + digest))
