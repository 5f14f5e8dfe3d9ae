"""The kernels' normalisations ``sigma_d`` in d = 1, 2, 3 dimensions.

Contract
--------
``W(r, h) = sigma_d / h^d * w(|r| / h)`` integrates to one over the d-ball of radius
``kappa h`` (docs/conventions.md, the d-dimensional kernels).  ``SIGMA[name]`` holds
``(sigma_1, sigma_2, sigma_3)`` for every kernel of the registry, None where the kernel
is not defined in that dimension (none today).  The Wendland kernels' 1D values belong
to their 1D shapes and the d = 2, 3 values to their d >= 2 shapes
(``sphconv.kernels.shapes``).  The Gaussian ``exp(-q^2) - exp(-9)`` cut at q = 3 is
renormalised for its cut in each dimension:

* d = 1: ``2 int_0^3 (e^-q^2 - e^-9) dq = sqrt(pi) erf(3) - 6 e^-9``;
* d = 2: ``2 pi int_0^3 (e^-q^2 - e^-9) q dq = pi (1 - 10 e^-9)``;
* d = 3: ``4 pi int_0^3 (e^-q^2 - e^-9) q^2 dq = pi^1.5 erf(3) - 42 pi e^-9``.

To add a kernel, add its three values here.
"""
from __future__ import annotations

import math

from sphconv.kernels.shapes import GAUSS_CUT, GAUSS_TAIL

__all__ = ["SIGMA"]

_PI = math.pi
_TAIL = math.exp(-9.0)

#: ``(sigma_1, sigma_2, sigma_3)`` per kernel name (None: not defined in that dimension).
SIGMA = {
    "cubic_spline": (2.0 / 3.0, 10.0 / (7.0 * _PI), 1.0 / _PI),
    "quintic_spline": (1.0 / 120.0, 7.0 / (478.0 * _PI), 1.0 / (120.0 * _PI)),
    "wendland_c2": (5.0 / 8.0, 7.0 / (4.0 * _PI), 21.0 / (16.0 * _PI)),
    "wendland_c4": (3.0 / 4.0, 9.0 / (4.0 * _PI), 495.0 / (256.0 * _PI)),
    "wendland_c6": (55.0 / 64.0, 39.0 / (14.0 * _PI), 1365.0 / (512.0 * _PI)),
    "gaussian": (1.0 / (math.sqrt(math.pi) * math.erf(GAUSS_CUT) - 2.0 * GAUSS_CUT * GAUSS_TAIL),
                 1.0 / (_PI * (1.0 - 10.0 * _TAIL)),
                 1.0 / (_PI ** 1.5 * math.erf(3.0) - 42.0 * _PI * _TAIL)),
}
