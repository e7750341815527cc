"""The scalar functions of the approximators, compiled: exp, softplus, the sigmoid, SiLU and dSiLU.

``exp_neg`` is ferl's own e^-t (within 1 ulp, in plain arithmetic so that loops over it vectorize); every
activation below is built on it, so the free-energy, expected-energy and neural-net kernels share one
exponential. SiLU and dSiLU are the activations of Elfwing, Uchibe & Doya (2018), "Sigmoid-weighted linear
units for neural network function approximation in reinforcement learning", Neural Networks 107:

    silu(z)  = z * sigma(z)
    dsilu(z) = d silu / dz = sigma(z) * (1 + z * (1 - sigma(z)))
    d dsilu / dz = sigma(z) * (1 - sigma(z)) * (2 + z * (1 - 2 * sigma(z)))
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from ferl.compiled import kernel


@kernel(inline="always")
def softplus(z):
    """log(1 + e^z), stable for large |z|."""
    if z > 0.0:
        return z + math.log1p(math.exp(-z))
    return math.log1p(math.exp(z))


def _float64_from_bits(bits):
    """The float64 whose IEEE-754 bit pattern is the int64 ``bits`` (the compiled kernels use the
    overload below; this Python body serves ``NUMBA_DISABLE_JIT=1``)."""
    return float(np.int64(bits).view(np.float64))


@intrinsic
def _bitcast_int64_to_float64(typingctx, bits):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@overload(_float64_from_bits, inline="always", jit_options={"cache": True})
def _float64_from_bits_compiled(bits):
    return lambda bits: _bitcast_int64_to_float64(bits)


_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that n * _LN2_HI is exact (fdlibm's constants)
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_EXP_TAYLOR = tuple(1.0 / math.factorial(k) for k in range(14))


@kernel(inline="always")
def exp_neg(t):
    """e^-t for t >= 0 within 1 ulp (NaN stays NaN), in plain arithmetic so that loops over it vectorize.

    A libm ``exp`` is a call, which keeps a loop scalar, and the action values need about a hundred
    exponentials per learning step. Cody-Waite reduction e^-t = 2^-n e^r with |r| <= ln(2)/2, a degree-13
    Taylor polynomial for e^r (truncation error < 4e-18) and the exponent bits of 2^-n; t is capped at 708,
    where e^-t is already below 1e-307.
    """
    t = min(float(t), 708.0)  # float64 whatever the argument's type
    n = math.floor(t * _INV_LN2 + 0.5)
    r = (n * _LN2_HI - t) + n * _LN2_LO
    c = _EXP_TAYLOR
    p = c[13]
    p = p * r + c[12]
    p = p * r + c[11]
    p = p * r + c[10]
    p = p * r + c[9]
    p = p * r + c[8]
    p = p * r + c[7]
    p = p * r + c[6]
    p = p * r + c[5]
    p = p * r + c[4]
    p = p * r + c[3]
    p = p * r + c[2]
    p = p * r + c[1]
    p = p * r + c[0]
    n_int = int(n) if n == n else 0  # n is NaN only when t is, and then p is NaN already
    return p * _float64_from_bits(np.int64(1023 - n_int) << 52)


@kernel(inline="always")
def sigmoid(z):
    """Eq. 6, stable for large |z|: 1 / (1 + e^-z) for z >= 0, e^z / (1 + e^z) below (a select, no branch)."""
    return sigmoid_given_exp(z, exp_neg(abs(z)))


@kernel(inline="always")
def sigmoid_given_exp(z, e):
    """sigma(z) from e = e^-|z| (computed already, e.g. in a loop of its own that vectorizes), without
    cancellation on either side. (At z = 0 both sides give 1/2.)"""
    return (1.0 if z >= 0.0 else e) / (1.0 + e)


@kernel(inline="always")
def silu(z):
    """SiLU, z * sigma(z): the expected contribution z_k h_k of a hidden node of an RBM, and the 2018 paper's
    hidden activation."""
    return z * sigmoid(z)


@kernel(inline="always")
def dsilu(z):
    """dSiLU, sigma(z) * (1 + z * (1 - sigma(z))): the derivative of :func:`silu`."""
    s = sigmoid(z)
    return s * (1.0 + z * (1.0 - s))


@kernel(inline="always")
def dsilu_derivative(z):
    """d dsilu / dz = sigma(z) (1 - sigma(z)) (2 + z (1 - 2 sigma(z)))."""
    s = sigmoid(z)
    return s * (1.0 - s) * (2.0 + z * (1.0 - 2.0 * s))
