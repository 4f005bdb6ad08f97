"""The error function in numpy, so the onboard analysis does not import scipy.

``scipy.special`` alone adds ~23 MB of resident memory to a process (its extension modules
and the scipy core they pull in), a third of an onboard service's 80 MB budget, for the one
function the analysis needs. These are the rational approximations of the Cephes library
(S. L. Moshier, ``ndtr.c``), the same ones scipy's ``erf``/``erfc`` are built on: relative
error ~1e-16 on [0, 1] (erf) and [1, 8) (erfc), and ~1e-15 beyond. Arguments with
|x| ≥ 6 give erf = ±1 exactly (erfc(6) = 2e-17 is below half an ulp of 1), so only the
elements that need the polynomials are evaluated: in the fit's window sums most are far.
"""

from __future__ import annotations

import numpy as np

__all__ = ["erf", "erfc"]

# Cephes ndtr.c coefficients, highest power first (the leading 1 of the monic
# denominators U, Q, S is implicit).
_T = (
    9.60497373987051638749e0,
    9.00260197203842689217e1,
    2.23200534594684319226e3,
    7.00332514112805075473e3,
    5.55923013010394962768e4,
)
_U = (
    3.35617141647503099647e1,
    5.21357949780152679795e2,
    4.59432382970980127987e3,
    2.26290000613890934246e4,
    4.92673942608635921086e4,
)
_P = (
    2.46196981473530512524e-10,
    5.64189564831068821977e-1,
    7.46321056442269912687e0,
    4.86371970985681366614e1,
    1.96520832956077098242e2,
    5.26445194995477358631e2,
    9.34528527171957607540e2,
    1.02755188689515710272e3,
    5.57535335369399327526e2,
)
_Q = (
    1.32281951154744992508e1,
    8.67072140885989742329e1,
    3.54937778887819891062e2,
    9.75708501743205489753e2,
    1.82390916687909736289e3,
    2.24633760818710981792e3,
    1.65666309194161350182e3,
    5.57535340817727675546e2,
)
_R = (
    5.64189583547755073984e-1,
    1.27536670759978104416e0,
    5.01905042251180477414e0,
    6.16021097993053585195e0,
    7.40974269950448939160e0,
    2.97886665372100240670e0,
)
_S = (
    2.26052863220117276590e0,
    9.39603524938001434673e0,
    1.20489539808096656605e1,
    1.70814450747565897222e1,
    9.60896809063285878198e0,
    3.36907645100081516050e0,
)
_ERF_ONE = 6.0  # |x| beyond which erf(x) rounds to ±1
_MAXLOG = 7.09782712893383996732e2  # log of the largest double: exp(-x²) underflows beyond


def _polevl(x: np.ndarray, coef: tuple[float, ...]) -> np.ndarray:
    out = np.full_like(x, coef[0])
    for c in coef[1:]:
        out *= x
        out += c
    return out


def _p1evl(x: np.ndarray, coef: tuple[float, ...]) -> np.ndarray:
    """Monic polynomial x^n + coef[0]·x^(n−1) + …"""
    out = x + coef[0]
    for c in coef[1:]:
        out *= x
        out += c
    return out


def _erf_small(x: np.ndarray) -> np.ndarray:
    """erf on |x| ≤ 1."""
    z = x * x
    return x * _polevl(z, _T) / _p1evl(z, _U)


def _erfc_pos(a: np.ndarray) -> np.ndarray:
    """erfc on a ≥ 1 with exp(−a²) representable."""
    e = np.exp(-a * a)
    mid = a < 8.0
    pq = e * _polevl(a, _P) / _p1evl(a, _Q)
    if mid.all():
        return pq
    return np.where(mid, pq, e * _polevl(a, _R) / _p1evl(a, _S))


def erf(x: np.ndarray | float) -> np.ndarray:
    """Error function, elementwise (a float64 array of the shape of ``x``)."""
    xa = np.asarray(x, dtype=float)
    out = np.empty_like(xa)
    np.sign(xa, out=out)  # erf for |x| ≥ 6 (and nan stays nan)
    flat, xf = out.reshape(-1), xa.reshape(-1)
    near = np.flatnonzero(np.abs(xf) < _ERF_ONE)
    if near.size:
        xn = xf[near]
        an = np.abs(xn)
        small = an <= 1.0
        val = _erf_small(np.clip(xn, -1.0, 1.0))
        if not small.all():
            big = np.copysign(1.0 - _erfc_pos(np.maximum(an, 1.0)), xn)
            val = np.where(small, val, big)
        flat[near] = val
    return out


def erfc(x: np.ndarray | float) -> np.ndarray:
    """Complementary error function, elementwise, accurate in the far tail (x ≫ 1)."""
    xa = np.asarray(x, dtype=float)
    a = np.abs(xa)
    far = a * a > _MAXLOG
    y = np.where(far, 0.0, _erfc_pos(np.where(far | (a < 1.0), 1.0, a)))
    y = np.where(xa < 0.0, 2.0 - y, y)
    return np.where(a < 1.0, 1.0 - _erf_small(np.clip(xa, -1.0, 1.0)), y)
