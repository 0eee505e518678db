"""Elementary functions the contact laws call every step, cheaper than the libm calls Taichi
emits (ti.pow(x, 1/3) is an exp and a log per call; the laws need a cube root several times per
contact and step).
"""
import taichi as ti

from .runtime import real

# x^(1/3) from the bits of x: dividing the biased exponent (and mantissa) by 3 and adding back
# 2/3 of the bias gives a first guess within ~3.5 % (the classic integer trick for cbrt).
_CBRT_MAGIC_F64 = 0x2A9F7893782DA1CE
_CBRT_MAGIC_F32 = 0x2A5137A0


@ti.func
def cbrt_pos(x):
    """x^(1/3) for x > 0, 0 for x ≤ 0: a first guess from the bits of x, then Halley steps
    y ← y (t + 2) / (2t + 1) with t = y³/x (as y³ · (1/x): 1/x once, for x whose reciprocal is
    finite, i.e. not subnormal), each of which cubes the relative error (3.5 % → 1e-4 → 1e-12 →
    round-off): three in f64, two in f32. Relative error within a few ulp of x^(1/3)."""
    out = 0.0 * x  # the type of x (the run's float)
    if x > 0.0:
        y = out
        if ti.static(real() == ti.f64):
            bits = ti.bit_cast(ti.cast(x, ti.f64), ti.u64)
            y = ti.bit_cast(bits // ti.u64(3) + ti.u64(_CBRT_MAGIC_F64), ti.f64)
        else:
            bits = ti.bit_cast(ti.cast(x, ti.f32), ti.u32)
            y = ti.bit_cast(bits // ti.u32(3) + ti.u32(_CBRT_MAGIC_F32), ti.f32)
        rx = 1.0 / x  # one division here, one per step below (y³/x would be a second)
        for _k in ti.static(range(3 if real() == ti.f64 else 2)):
            t = y * y * y * rx  # ≈ 1: no intermediate overflow or underflow, even near the range ends
            y *= (t + 2.0) / (2.0 * t + 1.0)
        out = y
    return out
