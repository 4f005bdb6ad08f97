"""Peak search by Mariscotti's generalized second difference (NIM 50 (1967) 309).

The second difference S = N[i+1] − 2N[i] + N[i−1], smoothed z times with a w-channel box,
is the convolution of the counts with a kernel C(z, w) whose coefficients sum to zero, so a
linear background vanishes and a peak leaves a negative lobe flanked by two positive ones.
Its standard deviation is F = √(Σ C² N). A peak is where S < −f·F at a local minimum of S
and the lobe has the shape a Gaussian gives; the shape tests reject Compton edges and the
low-level-discriminator edge (one-sided lobes) and backscatter bumps (lobes much wider
than the resolution allows).

The box width follows the resolution (w ≈ 0.6·FWHM, odd). Instead of becquerel's N×N
kernel matrix we keep w piecewise constant over bands of channels and convolve each band
with its own small kernel: O(N·len(C)) time and O(N) memory.

For counts that are small non-negative integers (every measured spectrum) S comes from
running sums instead: a box of width w is (1 − Eʷ)/(1 − E) in the delay operator E, so
C = (1 − E)²·box⁵ = (1 − Eʷ)⁵/(1 − E)³, i.e. S is six taps w apart, with the binomial
weights of (1 − x)⁵, into the third running sum of the padded counts. Three cumulative sums
over the spectrum and one six-column product per band replace a dot product of len(C) per
channel. In integers every step is exact, so S is bit for bit what the convolution gives;
anything else (a residual spectrum, huge counts) takes the convolution.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shared.spectra.units import sigma_from_fwhm

__all__ = ["BandPlan", "Candidates", "band_plan", "mariscotti", "search_channels", "search_floor"]

# Allowed odd box widths: roughly geometric so a 4096-channel spectrum has few bands.
_WIDTHS = np.array([1, 3, 5, 7, 9, 11, 13, 15, 17, 21, 25, 29, 33, 39, 45, 51, 59, 67, 77, 87])
_WIDTHS = np.concatenate([_WIDTHS, (_WIDTHS[-1] * 1.15 ** np.arange(1, 30)).astype(int) | 1])
_WIDTHS_F = _WIDTHS.astype(float)  # searchsorted on a float array of the same dtype is fast
# S = Σₖ _TAPS[k]·T[first + k·w] with T the third running sum: −(1 − x)⁵, terms reversed so
# the taps run forward (positive strides).
_TAPS = np.array([-1.0, 5.0, -10.0, 10.0, -5.0, 1.0])
_TAPS.setflags(write=False)
_LEAD = 3  # zeros before the padded counts: the first tap of the first band reads T[0]
# Below this T, every product and partial sum of the taps (Σ|taps| = 32) is an exact integer.
_EXACT_T = 2.0**53 / 32.0


@dataclass(frozen=True)
class Candidates:
    """Peaks found by the search, as parallel arrays (one entry per peak)."""

    index: np.ndarray  # channel index of the S minimum
    centroid_ch: np.ndarray  # refined centroid, channel-index coordinates
    significance: np.ndarray  # −S/F at the minimum
    fwhm_ch: np.ndarray  # FWHM (channels) the search assumed there

    def __len__(self) -> int:
        return int(self.index.size)


@lru_cache(maxsize=256)
def _kernel(z: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """C(z, w) = [1, −2, 1] * box_w^{*z} and its square (read-only, cached)."""
    k = np.array([1.0, -2.0, 1.0])
    box = np.ones(w)
    for _ in range(z):
        k = np.convolve(k, box)
    k2 = k * k
    k.setflags(write=False)
    k2.setflags(write=False)
    return k, k2


@dataclass(frozen=True)
class BandPlan:
    """How the search convolves a spectrum of one FWHM(channel) curve: bands of channels with
    one box width each, their kernels, and the per-channel lobe width a Gaussian gives.

    It depends only on the FWHM per channel (the calibration and resolution), not on the
    counts, so ``analyze`` builds it once per calibration and resolution and reuses it.
    """

    fwhm_ch: np.ndarray  # read-only
    widths: np.ndarray  # box width per channel (read-only)
    z: int
    half_max: int  # padding each side: half the longest kernel
    bands: tuple[tuple[int, int, int, int, np.ndarray, np.ndarray], ...]  # lo, hi, a, b, C, C²
    expected_w: np.ndarray  # negative-lobe width of a Gaussian of the expected FWHM
    span: np.ndarray  # side-lobe search window per channel (int)
    band_of: np.ndarray  # band index per channel
    k2_rows: np.ndarray  # (band, longest kernel) C² of each band, centred, zero-padded
    lobe_rows: np.ndarray  # (channel, 2): expected_w and span, for one gather per search
    # F² ≥ screen_m·ΣN over the 2r + 1 channels around c where C² ≥ screen_m (r per band,
    # chosen for the largest bound, ~0.4 of ΣC²): per channel, the indices into the first
    # running sum T₁ whose difference is that ΣN, and screen_m. See search_channels.
    screen_idx: np.ndarray  # (channel, 2) intp
    screen_m: np.ndarray
    # Per band for the running-sum S: its channels, and the (channels, z + 1) taps as a
    # slice of the view G[i, j] = T[i + j] of the running sum T (rows one channel apart,
    # columns w apart). Empty when z ≠ 5 (the taps are those of (1 − x)⁵).
    tap_bands: tuple[tuple[slice, tuple[slice, slice]], ...] = ()
    tap_cols: int = 0  # columns of G: the widest band's z·w + 1
    # Bound on the last running sum T below which both ways of computing S are exact (see
    # _second_difference_taps), so the two never differ.
    exact_t_max: float = 0.0


def band_plan(fwhm_ch: np.ndarray, z: int = 5, w_factor: float = 0.6) -> BandPlan:
    """Bands, kernels and lobe widths for the expected FWHM (channels) at every channel."""
    fwhm_ch = np.array(fwhm_ch, dtype=float)
    n = fwhm_ch.size
    want = np.maximum(w_factor * fwhm_ch, 1.0)
    # Each channel takes the nearest allowed width: the band edges are where the wanted width
    # crosses the midpoints between allowed ones. FWHM(E) almost always rises with channel,
    # so a search of 50 midpoints in the channels replaces one of 4096 channels in the widths.
    mids = 0.5 * (_WIDTHS_F[1:] + _WIDTHS_F[:-1])
    if np.all(want[1:] >= want[:-1]):
        cut = np.searchsorted(want, mids, side="right")  # first channel above each midpoint
        edges = np.concatenate(([0], cut, [n]))  # sorted: drop repeats (empty bands)
        edges = edges[np.concatenate(([True], edges[1:] != edges[:-1]))]
        starts, stops = edges[:-1], edges[1:]
        band_w = _WIDTHS[np.searchsorted(cut, starts, side="right")]
        widths = np.repeat(band_w, stops - starts)
    else:
        w_idx = np.searchsorted(mids, want, side="right")
        widths = _WIDTHS[w_idx]
        breaks = np.flatnonzero(np.diff(w_idx)) + 1
        starts = np.concatenate(([0], breaks))
        stops = np.concatenate((breaks, [n]))
    half_max = (3 + z * (int(widths.max()) - 1)) // 2
    bands = []
    tap_bands = []
    band_of = np.empty(n, dtype=np.intp)
    k2_rows = np.zeros((starts.size, 2 * half_max + 1))
    abs_sum = 0.0
    screen_r = np.empty(n, dtype=np.intp)
    screen_m = np.empty(n)
    for i, (lo, hi) in enumerate(zip(starts.tolist(), stops.tolist(), strict=True)):
        w = int(widths[lo])
        k, k2 = _kernel(z, w)
        h = (k.size - 1) // 2
        a = lo + half_max - h
        bands.append((lo, hi, a, hi + half_max + h, k, k2))
        # Channel lo is the trailing sum ending at padded index a + 2h (a + 2h + _LEAD in T);
        # its z + 1 taps, w apart, reach back z·w = 2h + 3 from there, two entries before
        # the 2h + 1 that C covers (their weights cancel exactly), hence the _LEAD zeros.
        first = a + _LEAD + 2 * h - z * w
        tap_bands.append((slice(lo, hi), (slice(first, first + hi - lo), slice(0, z * w + 1, w))))
        band_of[lo:hi] = i
        k2_rows[i, half_max - h : half_max + h + 1] = k2
        abs_sum = max(abs_sum, float(np.abs(k).sum()))
        # min C² within r of the centre, for every r; keep the r of the largest (2r + 1)·min.
        least = np.minimum.accumulate(np.minimum(k2[h::-1], k2[h:]))
        r = int(np.argmax(least * (2.0 * np.arange(h + 1) + 1.0)))
        screen_r[lo:hi] = r
        screen_m[lo:hi] = least[r]
    sigma = sigma_from_fwhm(fwhm_ch)
    w = widths.astype(float)
    expected_w = 2.0 * np.sqrt(sigma**2 + z * (w**2 - 1.0) / 12.0 + 1.0 / 6.0)
    span = np.maximum(np.ceil(expected_w).astype(int), 2)
    lobe_rows = np.stack((expected_w, span.astype(float)), axis=1)
    # T₁[j] sums lead[: j + 1], and channel c sits at lead[c + half_max + _LEAD].
    centre = np.arange(n) + (half_max + _LEAD)
    screen_idx = np.stack((centre - screen_r - 1, centre + screen_r), axis=1)
    for a in (fwhm_ch, widths, expected_w, span, band_of, k2_rows, lobe_rows, screen_idx):
        a.setflags(write=False)
    screen_m.setflags(write=False)
    return BandPlan(
        fwhm_ch,
        widths,
        z,
        half_max,
        tuple(bands),
        expected_w,
        span,
        band_of,
        k2_rows,
        lobe_rows,
        screen_idx,
        screen_m,
        tuple(tap_bands) if z == 5 else (),
        z * int(widths.max()) + 1,
        # Counts N ≥ 0 give T[-1] ≥ C(half_max + 2, 2)·max N: with T[-1] below this,
        # Σ|C|·max N < 2⁵³ (the convolution is exact) and 32·T[-1] < 2⁵³ (the taps are).
        min(_EXACT_T, 2.0**53 / abs_sum * math.comb(half_max + 2, 2)),
    )


def _padded(values: np.ndarray, half: int) -> np.ndarray:
    """``values`` with its end values repeated ``half`` times on either side."""
    n = values.size
    out = np.empty(n + 2 * half)
    out[:half] = values[0]
    out[half : half + n] = values
    out[half + n :] = values[-1]
    return out


def mariscotti(
    counts: np.ndarray,
    fwhm_ch: np.ndarray,
    z: int = 5,
    w_factor: float = 0.6,
    variance: np.ndarray | None = None,
    plan: BandPlan | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed second difference S, its standard deviation F and the box width per channel.

    ``fwhm_ch`` is the expected FWHM in channels at every channel. ``variance`` is the
    per-channel variance when it is not the counts themselves (a residual spectrum: the
    fitted peaks subtracted, the Poisson variance still that of the measured counts).
    ``plan`` is ``band_plan(fwhm_ch, z, w_factor)`` when the caller has it already.
    """
    if plan is None:
        plan = band_plan(fwhm_ch, z, w_factor)
    s, var = _convolve(counts, variance, plan)
    return s, np.sqrt(np.maximum(var, 1e-12)), plan.widths


def _convolve(
    counts: np.ndarray, variance: np.ndarray | None, plan: BandPlan
) -> tuple[np.ndarray, np.ndarray]:
    """S and its variance Σ C² N (unfloored) at every channel, band by band."""
    s_ext, padded, _ = _second_difference(counts, plan, variance is None)
    padded_var = padded if variance is None else _padded(variance, plan.half_max)
    var = np.empty(counts.size)
    for lo, hi, a, b, _, k2 in plan.bands:
        var[lo:hi] = np.correlate(padded_var[a:b], k2, "valid")
    return s_ext[:-1], var


def _second_difference(
    counts: np.ndarray, plan: BandPlan, measured: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """S at every channel, then −inf (so that a reduceat may take n as a bound), the padded
    counts it was computed from, and their first running sum T₁ (exact integers) or None:
    by running sums where that is exact (see the module docstring), else band by band by
    convolution. ``measured`` False (a residual spectrum, fitted peaks subtracted: fractional
    counts) skips the test for integers, which would fail."""
    if measured and plan.tap_bands and _exact_counts(counts):
        by_taps = _second_difference_taps(counts, plan)
        if by_taps is not None:
            return by_taps
    padded = _padded(counts, plan.half_max)
    s = np.empty(counts.size + 1)
    s[-1] = -np.inf
    correlate = np.correlate
    for lo, hi, a, b, k, _ in plan.bands:
        # The kernels are symmetric, so correlate (less per-call overhead) = convolve.
        s[lo:hi] = correlate(padded[a:b], k, "valid")
    return s, padded, None


def _exact_counts(counts: np.ndarray) -> bool:
    """Whether every count is a non-negative integer.

    Then both ways of computing S add integers, exactly while the sums stay below 2⁵³ (which
    _second_difference_taps checks), so they agree to the bit; for anything else they would
    differ in rounding. rint(N) = |N| fails for a fraction, a negative count and NaN
    (np.absolute, unlike np.fabs, is a vectorised loop; count_nonzero is cheaper than a
    reduction).
    """
    return np.count_nonzero(np.not_equal(np.rint(counts), np.absolute(counts))) == 0


def _second_difference_taps(
    counts: np.ndarray, plan: BandPlan
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """S by six taps per channel into the third running sum T of the padded counts (None if
    T grows too large to be exact: ~3·10⁷ counts in a 4096-channel spectrum).

    Non-negative counts make T non-decreasing, so its last value bounds every running sum
    and, times Σ|taps| = 32, every partial sum of the taps. Each band is one product of a
    (channels, 6) strided view of T, rows one channel apart and columns w apart, with the
    taps: ~25 instructions a channel against a dot product of len(C) (up to 160) per channel.
    """
    n, half = counts.size, plan.half_max
    size = n + 2 * half + _LEAD
    lead = np.empty(size)
    lead[:_LEAD] = 0.0
    lead[_LEAD : _LEAD + half] = counts[0]
    lead[_LEAD + half : _LEAD + half + n] = counts
    lead[_LEAD + half + n :] = counts[-1]
    accumulate = np.add.accumulate
    # T, then room for G's last rows to reach past it (never read: no tap goes there).
    buf = np.empty(size + plan.tap_cols - 1)
    t1 = accumulate(lead)
    t = accumulate(accumulate(t1), out=buf[:size])
    if not t[-1] < plan.exact_t_max:
        return None
    # One strided view for all bands (slicing it is cheaper than building a view per band).
    g = np.ndarray((size, plan.tap_cols), float, buf, 0, (buf.itemsize, buf.itemsize))
    s = np.empty(n + 1)
    s[n] = -np.inf
    for out, taps in plan.tap_bands:
        np.einsum("ij,j->i", g[taps], _TAPS, out=s[out])
    return s, lead[_LEAD:], t1


def _variance_at(padded_var: np.ndarray, channels: np.ndarray, plan: BandPlan) -> np.ndarray:
    """Σ C² N at a few channels only: one window per channel (a strided view, gathered)
    against its band's C². The search needs F only at the local minima of S (a tenth of
    the channels), so this replaces half the convolution work."""
    width = plan.k2_rows.shape[1]
    step = padded_var.strides[0]
    # The read-only strided view sliding_window_view makes, without its ~10 µs of checks.
    view = np.ndarray((padded_var.size - width + 1, width), float, padded_var, 0, (step, step))
    view.flags.writeable = False
    return np.einsum("ij,ij->i", view[channels], plan.k2_rows[plan.band_of[channels]])


def _first_live_channel(counts: np.ndarray) -> int:
    """First channel of the first run of three non-empty channels (the LLD cut-off).

    Looked for in the first 256 channels, where the cut-off is, before the whole spectrum.
    The run usually starts at the first non-empty channel, so that is tried first.
    """
    for seg in (counts[:256], counts):
        nz = seg > 0
        live = np.flatnonzero(nz)
        if live.size < 3:
            continue
        first, _, third = live[:3].tolist()
        if third == first + 2:
            return first
        hits = (nz[:-2] & nz[1:-1] & nz[2:]).nonzero()[0]
        if hits.size:
            return int(hits[0])
    return 0


def _lld_hump_top(counts: np.ndarray, first: int, fwhm: float) -> int:
    """Channel where the smoothed spectrum stops rising after the LLD cut-off.

    Smoothing over two FWHM keeps noise from stopping the climb early; a real low-energy
    peak right above the cut-off is then merged into the hump and lost, which is the price
    of not reporting the hump itself as a peak.
    """
    w = max(5, round(2.0 * fwhm))
    seg = counts[first : first + 40 * w]
    if seg.size <= w:
        return first
    sm = np.convolve(seg, _box_mean(w), mode="valid")
    falling = sm[1:] < sm[:-1]
    top = int(falling.argmax())  # the first True, or 0 when there is none
    return first + (top if falling[top] else 0) + w // 2


@lru_cache(maxsize=64)
def _box_mean(w: int) -> np.ndarray:
    """The w-channel running-mean kernel, ones(w)/w (read-only, cached)."""
    k = np.ones(w) / w
    k.setflags(write=False)
    return k


def search_floor(counts: np.ndarray, fwhm_ch: np.ndarray, min_channel: int = 0) -> int:
    """Lowest channel where the search may report a peak (above the LLD edge).

    Nothing within three FWHM of the first live channel, nor before the top of the hump that
    the cut-off makes on a falling continuum (plus one FWHM). Identification uses it too:
    lines below it can be neither seen nor missed.
    """
    n = counts.size
    first = max(_first_live_channel(counts), min_channel)
    f_first = float(fwhm_ch[min(first, n - 1)])
    hump = _lld_hump_top(counts, first, f_first)
    return math.ceil(max(first + 3.0 * f_first, hump + f_first))


def search_channels(
    counts: np.ndarray,
    fwhm_ch: np.ndarray,
    *,
    threshold: float = 3.0,
    z: int = 5,
    w_factor: float = 0.6,
    min_channel: int = 0,
    lobe_width_max: float = 2.2,
    side_lobe_min: float = 0.05,
    lopsided_other: float = 0.3,
    side_lobe_max: float = 0.65,
    allow_doublet_lobes: bool = True,
    variance: np.ndarray | None = None,
    floor: int | None = None,
    plan: BandPlan | None = None,
) -> Candidates:
    """Find peaks in ``counts`` given the FWHM in channels at every channel.

    ``threshold`` is f in S < −f·F. ``side_lobe_min`` is the smallest side lobe, as a fraction
    of |S_min|, after allowing one standard deviation of noise (slightly negative: a broad
    backscatter bump next to a peak pulls its side lobe down). A lobe is *lopsided* when one
    side lobe exceeds ``side_lobe_max``·|S_min| and the other stays below
    ``lopsided_other``·|S_min|; lopsided lobes are edges and are rejected (an edge is
    antisymmetric, so its one side lobe is as deep as its negative lobe, while a Gaussian's
    are 0.46 of it). ``allow_doublet_lobes`` keeps a lopsided lobe whose other side lobe is
    still clearly positive (two close peaks); off, only clean singlets pass (used when
    estimating the resolution). ``variance`` as for ``mariscotti``. ``floor`` is the
    ``search_floor`` when the caller has it already, ``plan`` the ``band_plan`` of ``fwhm_ch``
    (then ``fwhm_ch``, ``z`` and ``w_factor`` are taken from it). ``lobe_width_max`` bounds
    the negative lobe width in units of the width a single Gaussian of the expected FWHM gives.
    """
    counts = np.asarray(counts, dtype=float)
    if plan is None:
        fwhm_ch = np.asarray(fwhm_ch, dtype=float)
        if fwhm_ch.shape != counts.shape:
            fwhm_ch = np.broadcast_to(fwhm_ch, counts.shape)
        plan = band_plan(fwhm_ch, z, w_factor)
    n = counts.size
    s_ext, padded, t1 = _second_difference(counts, plan, variance is None)
    s = s_ext[:n]
    neg = s < 0.0
    # Local minima of S below zero, then (F only where needed) those below −f·F.
    mid = s[1:-1]
    minima = (neg[1:-1] & (mid <= s[:-2]) & (mid < s[2:])).nonzero()[0] + 1
    s_min = s[minima]
    if t1 is not None and variance is None and threshold > 0.0:
        # F² ≥ screen_m·ΣN near c (from the exact running sum), so a minimum with
        # S² < f²·that bound fails S < −f·F whatever F is: drop it before computing F (nine
        # in ten minima are noise that shallow). The 0.999 keeps rounding out of it.
        ends = t1[plan.screen_idx[minima]]
        bound = plan.screen_m[minima] * (ends[:, 1] - ends[:, 0])
        keep = s_min * s_min >= (0.999 * threshold * threshold) * bound
        minima, s_min = minima[keep], s_min[keep]
    padded_var = padded if variance is None else _padded(variance, plan.half_max)
    f_min = np.sqrt(np.maximum(_variance_at(padded_var, minima, plan), 1e-12))
    hit = s_min < -threshold * f_min
    cand = minima[hit]
    if cand.size == 0:
        return _empty()
    if floor is None:
        floor = search_floor(counts if variance is None else variance, plan.fwhm_ch, min_channel)
    lowest, highest = max(floor, 3), n - 3
    # Negative-lobe bounds [lo, hi) for each candidate: the nearest sign changes (e: the last
    # channel of each run of one sign). Then the shape tests and the refinement per candidate
    # in plain floats (tens of candidates), the width and position first, so that the side
    # lobes are looked for only where they matter.
    ends = (neg[1:] != neg[:-1]).nonzero()[0]
    n_ends = ends.size
    rows = zip(
        cand.tolist(),
        np.searchsorted(ends, cand).tolist(),  # the run of c ends after ends[run - 1]
        f_min[hit].tolist(),
        plan.lobe_rows[cand].tolist(),
        strict=True,
    )
    kept, windows = [], []
    cand_l = cand.tolist()
    s_cand = s[cand].tolist()
    for c, run, noise, (expected_w, span) in rows:
        lo = int(ends[run - 1]) + 1 if run > 0 else 0
        hi = int(ends[run]) + 1 if run < n_ends else n
        if not lowest <= c < highest or hi - lo > lobe_width_max * expected_w + 2.0:
            continue
        span = int(span)
        left_lo, right_hi = max(lo - span, 0), min(hi + span, n)
        kept.append((c, noise, left_lo >= lo, right_hi <= hi, lo, hi, span))  # empty sides
        # max(S) in [lo − span, lo) and [hi, hi + span) (clipped), then S at c − 1, c, c + 1:
        # one reduceat over these bounds (it reduces a[i:j] where i < j, else takes a[i]).
        windows += (left_lo, lo, hi, right_hi, c - 1, c, c + 1, c + 2)
    if not kept:
        return _empty()
    # s_ext[n] = −inf, so that a bound of n is a valid index.
    found = np.maximum.reduceat(s_ext, windows).tolist()
    index, centroid, significance = [], [], []
    for i, (c, noise, no_left, no_right, lo, hi, span) in enumerate(kept):
        left, _, right, _, sm, s0, sp, _ = found[8 * i : 8 * i + 8]
        if no_left:
            left = -math.inf
        if no_right:
            right = -math.inf
        depth = -s0
        low_side, high_side = min(left, right), max(left, right)
        if low_side < side_lobe_min * depth - noise:
            continue
        # An edge is one-sided: a deep lobe on one side, little on the other. Two close peaks
        # also give one large side lobe (theirs add up between them) but keep the outer one,
        # or the large lobe leads to a neighbour's minimum no deeper than this one.
        if high_side > side_lobe_max * depth + noise and (
            not allow_doublet_lobes
            or (
                low_side < lopsided_other * depth
                and not _shares_lobe(cand_l, s_cand, c, depth, right > left, lo, hi, span)
            )
        ):
            continue
        # Parabolic refinement of the minimum.
        denom = sm - 2.0 * s0 + sp
        delta = 0.5 * (sm - sp) / denom if denom > 0 else 0.0
        index.append(c)
        centroid.append(c + min(max(delta, -0.5), 0.5))
        significance.append(depth / noise)
    if not index:
        return _empty()
    idx = np.array(index)
    return Candidates(idx, np.array(centroid), np.array(significance), plan.fwhm_ch[idx])


def _shares_lobe(
    cand: list[int],
    s_cand: list[float],
    c: int,
    depth: float,
    toward_high: bool,
    lo: int,
    hi: int,
    span: int,
) -> bool:
    """Whether the side lobe of the minimum at ``c`` (negative lobe [lo, hi), side window
    ``span``) on the side ``toward_high`` (higher channels) leads to another candidate's
    minimum within two side windows, no deeper than ``depth``: the lobe between two peaks
    about two FWHM apart holds both their lobes (Pb-212 238.6 keV beside Pb-214 295.2 keV at
    CsI resolution: 0.72–0.81 of the depth on that side, 0.27–0.36 outside, where an edge's
    is 0.03–0.17). A lobe that leads to a deeper minimum stays an edge's: the Compton edge
    of Co-60's 1332 keV beside its 1173 keV peak."""
    k = bisect_right(cand, c) if toward_high else bisect_left(cand, c) - 1
    if not 0 <= k < len(cand):
        return False
    other = cand[k]
    near = other - hi <= 2 * span if toward_high else lo - other <= 2 * span
    return near and -s_cand[k] <= depth


def _empty() -> Candidates:
    e = np.empty(0)
    return Candidates(np.empty(0, dtype=int), e, e, e)
