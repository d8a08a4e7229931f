"""One hand-made step shared by the controllers' value tests (tests/test_mutation_{certainty,dual,dual_pp}.py).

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
