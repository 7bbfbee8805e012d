"""Types and rotation maps shared by all kernels, built per precision.

Conventions (identical to PyElastica 1.0):

- A director matrix ``Q`` has the directors d1, d2, d3 as its *rows*; ``Q @ v_lab`` gives a
  vector's components in the local frame.
- ``rotate(Q, omega, s)`` returns ``exp(-s [omega]x) Q``: the frame turned by the angle
  ``s |omega|`` about the local axis ``omega`` (PyElastica's ``_rotate``).
- ``inv_rotate(Qa, Qb)`` returns the rotation vector that ``_inv_rotate`` gives for the pair
  (Qa, Qb): ``-theta * u`` where ``theta * u`` is the axis-angle of ``Qb @ Qa.T``. With that
  sign, curvature ``kappa = inv_rotate(Q_k, Q_k+1) / D_hat`` is positive for a frame that
  turns right-handedly about d_i along the rod.
"""

import functools
import math
from types import SimpleNamespace

import numpy as np
import warp as wp

_DTYPES = {"float32": wp.float32, "float64": wp.float64}


def wp_dtype(dtype) -> type:
    """Map ``"float32"``/``"float64"``/NumPy dtypes/Warp scalar types to a Warp scalar type."""
    if dtype in (wp.float32, wp.float64):
        return dtype
    try:
        name = np.dtype(dtype).name
    except TypeError as exc:
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}") from exc
    if name not in _DTYPES:
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}")
    return _DTYPES[name]


#: theta / sin(theta) = sum_n a_n s^n with s = sin^2(theta/2) and a_n = 4^n (n!)^2 / (2n + 1)!
#: (asin(x) / (x sqrt(1 - x^2)) at x^2 = s). Used for s < THETA_SERIES_MAX_S2 (theta < 0.28 rad),
#: where the terms left out are below 3e-18 (float64, 10 terms) / 1.3e-9 (float32, 5 terms) relative.
THETA_SERIES_MAX_S2 = 0.02


def _theta_series(terms: int) -> tuple:
    return tuple(4.0**n * math.factorial(n) ** 2 / math.factorial(2 * n + 1) for n in range(terms))


#: sin(theta) / theta = sum_n (-1)^n theta^2n / (2n + 1)! and (1 - cos(theta)) / theta^2 =
#: sum_n (-1)^n theta^2n / (2n + 2)!, used by ``rotation_matrix`` for theta^2 < ROTATION_SERIES_MAX_THETA2
#: (theta < 0.14 rad), where the terms left out are below 1e-20 (float64, 6 terms) / 5e-13
#: (float32, 4 terms) relative.
ROTATION_SERIES_MAX_THETA2 = 0.02


def _sin_series(terms: int) -> tuple:
    return tuple((-1.0) ** n / math.factorial(2 * n + 1) for n in range(terms))


def _versin_series(terms: int) -> tuple:
    return tuple((-1.0) ** n / math.factorial(2 * n + 2) for n in range(terms))


#: exp(x) = sum_n x^n / n! for |x| < EXP_SERIES_MAX_ABS (8 terms float64, 4 float32: the terms left
#: out are below 9e-20 / 2.5e-9 relative); used for the per-substep damping factors.
EXP_SERIES_MAX_ABS = 1.0 / 64.0


def estrin(coeffs: tuple, scalar, vec3=None):
    """A ``@wp.func`` p(x) = sum_i coeffs[i] x^i by Estrin's scheme, p = lo(x) + x^h hi(x) with h the
    largest power of two below the term count: ~log2(terms) dependent multiply-adds instead of
    Horner's one per term (these series sit on the critical path of a CPU substep). With ``vec3``
    it acts component-wise on that vector type."""
    n = len(coeffs)
    if n <= 2:
        c0 = float(coeffs[0])
        c1 = float(coeffs[1]) if n == 2 else 0.0
        if vec3 is None:
            if n == 1:

                @wp.func
                def p(x: scalar):
                    return scalar(c0)
            else:

                @wp.func
                def p(x: scalar):
                    return scalar(c0) + scalar(c1) * x
        elif n == 1:

            @wp.func
            def p(x: vec3):
                return vec3(scalar(c0), scalar(c0), scalar(c0))
        else:

            @wp.func
            def p(x: vec3):
                return vec3(scalar(c0), scalar(c0), scalar(c0)) + scalar(c1) * x

        return p
    h = 1 << ((n - 1).bit_length() - 1)
    squarings = h.bit_length() - 1
    lo, hi = estrin(coeffs[:h], scalar, vec3), estrin(coeffs[h:], scalar, vec3)
    if vec3 is None:

        @wp.func
        def p(x: scalar):
            xh = x
            for _ in range(wp.static(squarings)):
                xh = xh * xh
            return lo(x) + xh * hi(x)
    else:

        @wp.func
        def p(x: vec3):
            xh = x
            for _ in range(wp.static(squarings)):
                xh = wp.cw_mul(xh, xh)
            return lo(x) + wp.cw_mul(xh, hi(x))

    return p


@functools.cache
def linalg_funcs(dtype) -> SimpleNamespace:
    """Vector/matrix types and rotation helpers for one Warp scalar type."""
    scalar = wp_dtype(dtype)
    f64 = scalar == wp.float64
    vec3 = wp.types.vector(3, scalar)
    theta_over_sin = estrin(_theta_series(10 if f64 else 5), scalar)
    sin_over_theta = estrin(_sin_series(6 if f64 else 4), scalar)
    versin_over_theta2 = estrin(_versin_series(6 if f64 else 4), scalar)
    exp_series = estrin(tuple(1.0 / math.factorial(n) for n in range(8 if f64 else 4)), scalar, vec3)
    mat33 = wp.types.matrix((3, 3), scalar)
    module = f"warpworm_kernels_{scalar.__name__}"

    @wp.func
    def rotation_matrix(omega: vec3, scale: scalar):
        """exp(-scale [omega]x), PyElastica's ``_get_rotation_matrix`` (Rodrigues)."""
        w = omega * scale
        theta2 = wp.dot(w, w)
        if theta2 < scalar(ROTATION_SERIES_MAX_THETA2):
            # small angle (every drift of a resolved rod): sin(theta) u = a w and
            # (1 - cos(theta)) u u^T = b w w^T with a = sin(theta) / theta, b = (1 - cos(theta)) / theta^2
            # as series in theta^2 -- no sqrt, division or sin call (those were ~1/6 of a float64 CPU
            # substep). PyElastica's u = omega / (|omega| + 1e-14) changes the entries by at most
            # ~scale * 1e-14, below float64 resolution.
            a = sin_over_theta(theta2)
            b = versin_over_theta2(theta2)
            w0 = w[0]
            w1 = w[1]
            w2 = w[2]
            one = scalar(1.0)
            aw0 = a * w0
            aw1 = a * w1
            aw2 = a * w2
            bw0 = b * w0
            bw1 = b * w1
            return mat33(
                one - b * (w1 * w1 + w2 * w2),
                aw2 + bw0 * w1,
                -aw1 + bw0 * w2,
                -aw2 + bw0 * w1,
                one - b * (w0 * w0 + w2 * w2),
                aw0 + bw1 * w2,
                aw1 + bw0 * w2,
                -aw0 + bw1 * w2,
                one - b * (w0 * w0 + w1 * w1),
            )
        theta = wp.length(omega)
        u = omega / (theta + scalar(1.0e-14))
        theta = theta * scale
        s = wp.sin(theta)
        half = wp.sin(scalar(0.5) * theta)
        c1 = scalar(2.0) * half * half  # = 1 - cos(theta), without the cancellation
        u0 = u[0]
        u1 = u[1]
        u2 = u[2]
        one = scalar(1.0)
        return mat33(
            one - c1 * (u1 * u1 + u2 * u2),
            s * u2 + c1 * u0 * u1,
            -s * u1 + c1 * u0 * u2,
            -s * u2 + c1 * u0 * u1,
            one - c1 * (u0 * u0 + u2 * u2),
            s * u0 + c1 * u1 * u2,
            s * u1 + c1 * u0 * u2,
            -s * u0 + c1 * u1 * u2,
            one - c1 * (u0 * u0 + u1 * u1),
        )

    @wp.func
    def exp_near0(x: vec3):
        """Component-wise exp(x), from its series where all |x_i| < EXP_SERIES_MAX_ABS (the damping
        factors of a substep: no libm calls, which on the CPU also spill every live vector
        register, and one branch for the three), wp.exp elsewhere."""
        if wp.max(wp.max(wp.abs(x[0]), wp.abs(x[1])), wp.abs(x[2])) < scalar(EXP_SERIES_MAX_ABS):
            return exp_series(x)
        return vec3(wp.exp(x[0]), wp.exp(x[1]), wp.exp(x[2]))

    @wp.func
    def rotate(Q: mat33, omega: vec3, scale: scalar):
        """Advance a director matrix by the local angular velocity ``omega`` over ``scale``."""
        return rotation_matrix(omega, scale) * Q

    @wp.func
    def inv_rotate(Qa: mat33, Qb: mat33):
        """Rotation vector between two frames in PyElastica's sign (see module docstring).

        Uses the antisymmetric part of R = Qb Qa^T away from theta = pi, and the symmetric
        part near pi where the antisymmetric part vanishes (theta = pi +- 1e-2 or closer).
        """
        R = Qb * wp.transpose(Qa)
        v = vec3(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
        tr = wp.clamp(R[0, 0] + R[1, 1] + R[2, 2], scalar(-1.0), scalar(3.0))
        cos_theta = scalar(0.5) * tr - scalar(0.5)
        s2 = scalar(0.5) - scalar(0.5) * cos_theta  # sin^2(theta/2), exact for cos(theta) >= 0.5
        if s2 < scalar(THETA_SERIES_MAX_S2):
            # small angle (every Voronoi point of a resolved rod): theta / sin(theta) as its
            # series in s2 (below), to an ulp or two, sparing the acos and sin calls below.
            # PyElastica's theta + 1e-14 changes theta / sin(theta) by
            # ~theta * 1e-14 / 3 relative, below float64 resolution here.
            return v * (scalar(-0.5) * theta_over_sin(s2))
        theta = wp.acos(cos_theta) + scalar(1.0e-14)
        result = v * (scalar(-0.5) * theta / wp.sin(theta))
        if theta > scalar(3.1315926535897933):
            # near pi: sym(R) = cos(theta) I + (1 - cos(theta)) u u^T; take its best column
            ct = wp.cos(theta)
            col = vec3(R[0, 0] - ct, scalar(0.5) * (R[1, 0] + R[0, 1]), scalar(0.5) * (R[2, 0] + R[0, 2]))
            if R[1, 1] > R[0, 0] and R[1, 1] >= R[2, 2]:
                col = vec3(scalar(0.5) * (R[0, 1] + R[1, 0]), R[1, 1] - ct, scalar(0.5) * (R[2, 1] + R[1, 2]))
            elif R[2, 2] > R[0, 0] and R[2, 2] > R[1, 1]:
                col = vec3(scalar(0.5) * (R[0, 2] + R[2, 0]), scalar(0.5) * (R[1, 2] + R[2, 1]), R[2, 2] - ct)
            u = wp.normalize(col)
            if wp.dot(u, v) < scalar(0.0):
                u = -u
            result = -theta * u
        return result

    return SimpleNamespace(
        scalar=scalar,
        vec3=vec3,
        mat33=mat33,
        module=module,
        rotation_matrix=rotation_matrix,
        rotate=rotate,
        exp_near0=exp_near0,
        inv_rotate=inv_rotate,
    )
