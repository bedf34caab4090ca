"""The polynomial of `exp_lanes` (src/gp/simd.rs): p(r) = 1 + c1 r + ... + c7 r^7 with the least
largest relative error |p(r) / exp(r) - 1| on |r| <= ln 2 / 2 (plus a margin for the rounding of
the reduction), by Lawson's iteration of weighted least squares on Chebyshev points.
Usage: python scripts/fit_exp_polynomial.py (needs numpy; prints the coefficients and the error).
"""

import numpy as np

DEGREE = 7
HALF_WIDTH = np.log(2) / 2 + 1e-4

r = np.cos(np.linspace(0, np.pi, 4001)) * HALF_WIDTH
f = np.exp(r)
# Relative error of 1 + sum_i c_i r^i, linear in the c_i.
a = np.stack([r**i / f for i in range(1, DEGREE + 1)], axis=1)
b = (f - 1) / f
w = np.ones_like(r)
for _ in range(200):
    sw = np.sqrt(w)
    c, *_ = np.linalg.lstsq(a * sw[:, None], b * sw, rcond=None)
    err = a @ c - b
    w = w * np.abs(err)
    w /= w.sum()
print(f"largest relative error {np.abs(err).max():.3g}")
for i, ci in enumerate(c, 1):
    print(f"c{i} = {float(ci)!r}")
