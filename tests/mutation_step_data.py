"""One hand-made step, and an independent minimiser, shared by the controllers' value tests (tests/test_mutation_{certainty,dual,dual_pp}.py).

n = 2, m = 2, R = 4 runs: theta = [a1, a2, b1, b2], z = [y(k-1), y(k-2), u(k-2)], and the reference y*(k).
The tests copy these arrays before building a StepContext from them (``StepContext.from_arrays`` keeps what it
is given).
"""

import numpy as np

THETA = np.array([[0.5, -0.2, 1.5, 0.3],
                  [-0.4, 0.1, -0.8, 0.2],
                  [0.9, 0.05, 2.0, -0.6],
                  [0.1, 0.15, 0.7, 0.4]])
Z = np.array([[1.0, -0.5, 0.25],
              [0.3, 0.2, -1.0],
              [-2.0, 1.0, 0.5],
              [0.0, 0.4, 2.0]])
YREF = np.array([1.0, -0.5, 0.3, 2.0])


def argmin(V, lo, hi, n=601):
    """Row-wise minimiser of V (an R-vector function of an R-vector u) on [lo, hi], independent of dualopt's
    solver: the best of an ``n``-point grid, then 60 golden sections in the grid cells beside it."""
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    t = np.linspace(0.0, 1.0, n)
    grid = lo[None, :] + t[:, None] * (hi - lo)[None, :]
    i = np.argmin(np.array([V(g) for g in grid]), axis=0)
    step = (hi - lo) / (n - 1)
    a = np.maximum(lo, grid[i, np.arange(lo.size)] - step)
    b = np.minimum(hi, grid[i, np.arange(lo.size)] + step)
    g = (np.sqrt(5) - 1) / 2
    for _ in range(60):
        c, d = b - g * (b - a), a + g * (b - a)
        left = V(c) < V(d)
        b, a = np.where(left, d, b), np.where(left, a, c)
    return (a + b) / 2
