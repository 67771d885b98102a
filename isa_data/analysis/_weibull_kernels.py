"""Compiled log-likelihood of the rounded, truncated Weibull law (see weibull.py).

One pass over the distinct sizes with scalar arithmetic: the bootstrap evaluates it
about ten times per resample, and the NumPy form (a series per element where b t is
small) cost 5 ms a resample against about 0.1 ms here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Series of E_b and its b-derivatives where b t <= 0.1: 12 terms reach 1e-16 there;
# above it the closed forms lose at most about 1.5 digits to cancellation.
_SERIES = 12
_SERIES_BT = 0.1


@njit(cache=True, nogil=True, inline="always")
def _expo3(t, b):  # pragma: no cover - compiled
    """E_b(t) = expm1(b t) / b, dE/db and d2E/db2; series in b where b t is small."""
    if b == 0.0:
        return t, 0.5 * t * t, t * t * t / 3.0
    bt = b * t
    if bt <= _SERIES_BT:
        e = 0.0
        d1 = 0.0
        d2 = 0.0
        term = t  # t^j / j! at j = 1
        bj1 = 1.0  # b^(j-1)
        bj2 = 0.0  # b^(j-2)
        bj3 = 0.0  # b^(j-3)
        for j in range(1, _SERIES):
            e += bj1 * term
            d1 += (j - 1) * bj2 * term
            d2 += (j - 1) * (j - 2) * bj3 * term
            term = term * t / (j + 1)
            bj3 = bj2
            bj2 = bj1
            bj1 = bj1 * b
        return e, d1, d2
    ebt = math.exp(min(bt, 700.0))
    e = math.expm1(bt) / b
    d1 = (t * ebt - e) / b
    d2 = (t * t * ebt - 2.0 * d1) / b
    return e, d1, d2


@njit(cache=True, nogil=True)
def loglik(k, cnt, a, b, gamma):  # pragma: no cover - compiled
    """(log-likelihood, gradient (2,), Hessian (2, 2)) in (b, gamma).

    Bin of size k: latent volume in [k - 1/2, k + 1/2); A = G(k - 1/2), B = G(k + 1/2),
    G = exp(gamma) E_b(ln(v / a)); log-likelihood -A + ln(1 - e^-(B - A)).
    """
    c = math.exp(gamma)
    ll = 0.0
    grad = np.zeros(2)
    hess = np.zeros((2, 2))
    for i in range(k.size):
        w = cnt[i]
        tlo = math.log((k[i] - 0.5) / a)
        thi = math.log((k[i] + 0.5) / a)
        elo, e1lo, e2lo = _expo3(tlo, b)
        ehi, e1hi, e2hi = _expo3(thi, b)
        A = c * elo
        B = c * ehi
        D = B - A
        em = math.expm1(-D)
        if em >= 0.0:  # an empty bin: the likelihood is 0
            ll = -math.inf
            return ll, grad, hess
        ll += w * (math.log(-em) - A)
        Q = 1.0 / math.expm1(D)
        P = 1.0 + Q
        Ab = c * e1lo
        Bb = c * e1hi
        grad[0] += w * (-P * Ab + Q * Bb)
        grad[1] += w * (-P * A + Q * B)
        PQ = P * Q
        db = Ab - Bb
        dg = A - B
        hess[0, 0] += w * (-PQ * db * db - P * c * e2lo + Q * c * e2hi)
        hess[0, 1] += w * (-PQ * db * dg - P * Ab + Q * Bb)
        hess[1, 1] += w * (-PQ * dg * dg - P * A + Q * B)
    hess[1, 0] = hess[0, 1]
    return ll, grad, hess
