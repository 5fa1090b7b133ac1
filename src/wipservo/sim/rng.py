"""The one random generator of the closed loop: MRG32k3a as pure functions on floats.

MRG32k3a (P. L'Ecuyer, "Good parameters and implementations for combined multiple
recursive random number generators", Operations Research 47(1), 1999) combines two
order-3 multiple recursive generators modulo m1 = 2^32 - 209 and m2 = 2^32 - 22853; its
period is about 2^191. Its reference implementation works in double precision: every
intermediate product is an integer below 2^53, so the arithmetic is exact. That makes it
the generator of choice here: the same source gives the same bits as plain Python
(interpreted mode) and compiled by numba (compiled and batch modes), with no integer
width or overflow semantics to reconcile, and its six-number state is a slice of the
episode's float state array (``wipservo.sim.layout``), like every other memory of the
loop. It is the generator of L'Ecuyer's RngStreams, of Intel MKL's VSL_BRNG_MRG32K3A and
of cuRAND's ``curandStateMRG32k3a``.

State: ``X[o:o + 6] = (s10, s11, s12, s20, s21, s22)`` with the first triple in
[0, m1), the second in [0, m2), neither all zero. :func:`seed_state` derives it from a
run's seed through :class:`numpy.random.SeedSequence` (any non-negative integer, no
truncation to 32 or 64 bits).

Normal deviates use the Box-Muller transform on two uniforms, which gives two independent
deviates; the second is kept in the stream's state (``X[o + 6]``, flag ``X[o + 7]``) for
the next draw, so the state still describes the stream completely. Its sine and cosine
come from the branch-free :func:`wipservo.dynamics.trig.sincos`, the same bits in both
execution modes.
"""

from __future__ import annotations

import math

import numpy as np

from .._jitable import jitable
from ..dynamics.trig import sincos

__all__ = ["M1", "M2", "N_RNG", "mod_exact", "mrg32k3a_next", "rng_uniform", "rng_normal",
           "seed_state"]

M1 = 4294967087.0
M2 = 4294944443.0
_A12 = 1403580.0
_A13N = 810728.0
_A21 = 527612.0
_A23N = 1370589.0
_NORM = 2.328306549295727688e-10  # 1 / (m1 + 1)
_INV_M1 = 1.0 / M1
_INV_M2 = 1.0 / M2
_TWO_PI = 2.0 * math.pi
#: Floats of state per stream: the six of MRG32k3a, the spare normal and its flag.
N_RNG = 8


@jitable
def mod_exact(q: float, m: float, inv_m: float) -> float:
    """``q mod m`` in [0, m), exactly, for integers ``|q| < 2^53`` held in floats.

    The quotient is estimated with a product by ``inv_m = 1 / m`` instead of a division
    (a division costs several products); the estimate may be one off where ``q`` is
    within an ulp of a multiple of ``m``, and the two selects bring the remainder back:
    every product is an integer below 2^53, so the result is the exact remainder (the
    reference algorithm's, bit for bit).
    """
    r = q - math.floor(q * inv_m) * m
    r = r + m if r < 0.0 else r
    return r - m if r >= m else r


@jitable
def mrg32k3a_next(X: np.ndarray, o: int) -> float:
    """Advance the stream at ``X[o:o + 6]`` one step; the uniform deviate in (0, 1).

    The double-precision reference algorithm of L'Ecuyer (1999), Fig. 1.
    """
    s10, s11, s12 = float(X[o]), float(X[o + 1]), float(X[o + 2])
    s20, s21, s22 = float(X[o + 3]), float(X[o + 4]), float(X[o + 5])
    q1 = _A12 * s11 - _A13N * s10
    p1 = mod_exact(q1, M1, _INV_M1)
    q2 = _A21 * s22 - _A23N * s20
    p2 = mod_exact(q2, M2, _INV_M2)
    X[o], X[o + 1], X[o + 2] = s11, s12, p1
    X[o + 3], X[o + 4], X[o + 5] = s21, s22, p2
    return (p1 - p2 + M1) * _NORM if p1 <= p2 else (p1 - p2) * _NORM


@jitable
def rng_uniform(X: np.ndarray, o: int) -> float:
    """A uniform deviate in (0, 1) from the stream at ``X[o:o + 6]``."""
    return mrg32k3a_next(X, o)


@jitable
def rng_normal(X: np.ndarray, o: int) -> float:
    """A standard normal deviate from the stream at ``X[o:o + 8]``.

    Box-Muller: ``r = sqrt(-2 ln u1)``, ``(r cos 2 pi u2, r sin 2 pi u2)``; the cosine
    deviate is returned, the sine one kept for the next call.
    """
    if X[o + 7] != 0.0:
        X[o + 7] = 0.0
        return X[o + 6]
    u1 = mrg32k3a_next(X, o)
    u2 = mrg32k3a_next(X, o)
    r = math.sqrt(-2.0 * math.log(u1))
    sn, cs = sincos(_TWO_PI * u2)
    X[o + 6] = r * sn
    X[o + 7] = 1.0
    return r * cs


def seed_state(seed: int | np.random.SeedSequence, n_streams: int = 1) -> np.ndarray:
    """Initial states of ``n_streams`` independent streams for a run seed.

    Parameters
    ----------
    seed : int or numpy.random.SeedSequence
        The run's seed (any non-negative integer) or its seed sequence. Stream ``j`` is
        seeded from child ``j`` of ``SeedSequence(seed).spawn(n_streams)``.
    n_streams : int
        Number of streams (e.g. camera and on-board sensors: switching one noise model
        on leaves the other's draws unchanged).

    Returns
    -------
    ndarray, shape (n_streams * N_RNG,)
        The states, stream after stream (six float64 integers, no spare normal).
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(
        int(seed))
    out = np.empty(n_streams * N_RNG)
    for j in range(n_streams):
        # child j of ss, derived without mutating ss (SeedSequence.spawn would count)
        child = np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (j,),
                                       pool_size=ss.pool_size)
        words = child.generate_state(6, np.uint64)
        st = [float(int(w) % int(M1 if i < 3 else M2)) for i, w in enumerate(words)]
        if st[0] == st[1] == st[2] == 0.0:
            st[0] = 12345.0
        if st[3] == st[4] == st[5] == 0.0:
            st[3] = 12345.0
        out[j * N_RNG:j * N_RNG + 6] = st
        out[j * N_RNG + 6:(j + 1) * N_RNG] = 0.0
    return out
