"""Branch-free ``sincos`` built from IEEE +, -, * only (the one trigonometry of the plant).

``math.sin``/``math.cos`` call the C library, which numba cannot vectorize (no SVML
here), and a library call inside a loop over robots stops LLVM's loop vectorizer. This
module is the fdlibm algorithm written without branches and without library calls:

* Cody-Waite reduction ``x = k pi/2 + (y0 + y1)`` with ``k = rint(x 2/pi)`` (the
  1.5 * 2**52 rounding trick) and pi/2 split into 33 + 33 + 53 bits (fdlibm's
  ``pio2_1``, ``pio2_2``, ``pio2_2t``: the two-step branch of ``__ieee754_rem_pio2``,
  taken always),
* fdlibm's minimax kernels ``__kernel_sin`` / ``__kernel_cos`` on [-pi/4, pi/4]
  (FreeBSD msun, < 1 ulp),
* the quadrant ``k mod 4`` chosen with conditional expressions (selects; negation is
  exact).

The same source runs as plain Python and, registered with numba (``sim/_jit.py``),
compiled; every operation is a correctly rounded IEEE double operation without
contraction, so both give the same bits. Accuracy (tests/test_simd.py): within 1 ulp of
``math.sin``/``math.cos`` (libm) for |x| <= 1e3 and near multiples of pi/2. The 33-bit
split keeps ``k * pio2_1`` exact for |x| < 2**20 pi/2 ~ 1.6e6; beyond that the error
grows, and for |x| >= 2**51 (or non-finite x) the result is meaningless / NaN.
"""

from __future__ import annotations

from .._jitable import jitable

__all__ = ["sincos"]

_INVPIO2 = float.fromhex("0x1.45f306dc9c883p-1")     # 2/pi
_PIO2_1 = float.fromhex("0x1.921fb544p+0")           # first 33 bits of pi/2
_PIO2_2 = float.fromhex("0x1.0b4611a6p-34")          # next 33 bits
_PIO2_2T = float.fromhex("0x1.3198a2e037073p-69")    # pi/2 - pio2_1 - pio2_2
_RND = 6755399441055744.0                             # 1.5 * 2**52: x + RND - RND = rint(x)

_S1 = float.fromhex("-0x1.5555555555549p-3")
_S2 = float.fromhex("0x1.111111110f8a6p-7")
_S3 = float.fromhex("-0x1.a01a019c161d5p-13")
_S4 = float.fromhex("0x1.71de357b1fe7dp-19")
_S5 = float.fromhex("-0x1.ae5e68a2b9cebp-26")
_S6 = float.fromhex("0x1.5d93a5acfd57cp-33")
_C1 = float.fromhex("0x1.555555555554cp-5")
_C2 = float.fromhex("-0x1.6c16c16c15177p-10")
_C3 = float.fromhex("0x1.a01a019cb159p-16")
_C4 = float.fromhex("-0x1.27e4f809c52adp-22")
_C5 = float.fromhex("0x1.1ee9ebdb4b1c4p-29")
_C6 = float.fromhex("-0x1.8fae9be8838d4p-37")


@jitable
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) within 1 ulp, from one argument reduction, branch-free."""
    k = (x * _INVPIO2 + _RND) - _RND
    t = x - k * _PIO2_1              # exact
    w = k * _PIO2_2                  # exact
    r = t - w
    w = k * _PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    # fdlibm __kernel_sin(y0, y1, 1) and __kernel_cos(y0, y1)
    z = y0 * y0
    v = z * z
    rs = _S2 + z * (_S3 + z * _S4) + z * v * (_S5 + z * _S6)
    vs = z * y0
    ks = y0 - ((z * (0.5 * y1 - vs * rs) - y1) - vs * _S1)
    rc = z * (_C1 + z * (_C2 + z * _C3)) + v * v * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    wc = 1.0 - hz
    kc = wc + (((1.0 - wc) - hz) + (z * rc - y0 * y1))
    # quadrant: q = k - 4 rint(k / 4) in {-2, -1, 0, 1, 2}; q = +-2 are the same quadrant
    q = k - 4.0 * ((k * 0.25 + _RND) - _RND)
    odd = q == 1.0 or q == -1.0
    a = kc if odd else ks
    b = ks if odd else kc
    s = -a if (q < -0.5 or q > 1.5) else a
    c = -b if (q > 0.5 or q < -1.5) else b
    return s, c
