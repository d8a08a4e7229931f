"""One comparison of a run on the two engines, shared by the compiled engine's tests (tests/test_compiled*.py).

The numpy engine is the reference; the compiled engine (dualopt.compiled) must give the same runs: the same stop
indices, series, event rows (step, run, kind), event texts (their numbers to the 6 digits they are printed with)
and event data.
"""

import re

import numpy as np

from dualopt.simulate import run_config

#: the per-step series compared to ``tol`` (the others, k, y_ref, ..., to 1e-9)
SERIES = ("y", "u", "e", "eta", "theta_hat")
#: a number as the event texts print one (``.6g`` and friends)
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?inf|nan")


def run_both(cfg):
    """``(numpy engine's run, compiled engine's run)`` of the configuration ``cfg`` (a RunConfig dict)."""
    return run_config(cfg, engine="numpy"), run_config(cfg, engine="compiled")


def assert_same_data(x, y, tol):
    """An event's ``data`` (the step's problem, its u, ...) equal on both engines: same keys, values to ``tol``.

    Parameters
    ----------
    x, y : object
        The numpy engine's and the compiled engine's data: dicts, lists and tuples are compared item by item,
        strings, None and booleans exactly, numbers and numeric arrays to ``tol`` (absolute and relative; NaN
        equals NaN).
    tol : float
        The tolerance.
    """
    if isinstance(x, dict):
        assert isinstance(y, dict) and set(x) == set(y), (sorted(x or {}), sorted(y or {}))
        for key in x:
            assert_same_data(x[key], y[key], tol)
    elif isinstance(x, str) or x is None or isinstance(x, bool):
        assert x == y
    elif isinstance(x, (list, tuple)) and any(isinstance(v, (str, dict, list, tuple)) or v is None for v in x):
        assert isinstance(y, (list, tuple)) and len(x) == len(y)
        for xv, yv in zip(x, y):
            assert_same_data(xv, yv, tol)
    else:
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        assert xa.shape == ya.shape
        np.testing.assert_allclose(ya, xa, rtol=tol, atol=tol, equal_nan=True)


def assert_same_runs(a, b, tol=1e-12):
    """Two results of one configuration, ``a`` from the numpy engine and ``b`` from the compiled one, the same.

    Parameters
    ----------
    a, b : dualopt.result.SimulationResult
        The numpy engine's and the compiled engine's result.
    tol : float
        Tolerance of the series of :data:`SERIES` (relative to ``1 + |x|`` per run, equal infinities equal;
        absolute and relative on the whole arrays) and of the event data (:func:`assert_same_data`); the other series (k, y_ref, theta_true,
        the law's info) agree to 1e-9, every series with the same dtype and shape, NaN where the other has NaN.
    """
    np.testing.assert_array_equal(a.stop_index, b.stop_index)
    assert set(a.series) == set(b.series)
    for r in range(a.n_runs):
        ra, rb = a.run(r), b.run(r)
        for key in SERIES:
            x, y = ra[key], rb[key]
            assert x.shape == y.shape, key
            with np.errstate(invalid="ignore"):  # inf - inf: equal infinities are compared by x == y
                close = (x == y) | (np.abs(x - y) <= tol * (1 + np.abs(x)))
            assert np.all(close), (key, r, np.max(np.abs(x - y)))
        for key in ("k", "y_ref", "theta_true", "alpha", "lam", "u_c", "u_l", "solver_status"):
            if key in ra.series:
                np.testing.assert_allclose(rb[key], ra[key], rtol=1e-9, atol=1e-9, err_msg=key)
    for key in a.series:  # whole arrays too: stopped runs carry zeros / their frozen estimate / NaN info, and the
        x, y = np.asarray(a.series[key]), np.asarray(b.series[key])  # steps after every run stopped 0 or NaN
        assert (x.dtype, x.shape) == (y.dtype, y.shape), (key, x.dtype, y.dtype, x.shape, y.shape)
        t = tol if key in SERIES else 1e-9
        np.testing.assert_allclose(y, x, rtol=t, atol=t, equal_nan=True, err_msg=key)
    # the rows, with the types of their step and run (Python ints on both engines)
    ka = [(e.k, e.run, e.kind, type(e.k), type(e.run)) for e in a.events]
    kb = [(e.k, e.run, e.kind, type(e.k), type(e.run)) for e in b.events]
    assert ka == kb
    for ea, eb in zip(a.events, b.events):  # one definition of the event texts, and the same data
        assert NUMBER.sub("#", ea.message) == NUMBER.sub("#", eb.message), (ea.message, eb.message)
        # the numbers in the texts, printed to 6 significant digits: equal to that precision
        np.testing.assert_allclose([float(x) for x in NUMBER.findall(eb.message)],
                                   [float(x) for x in NUMBER.findall(ea.message)], rtol=2e-6, atol=1e-12,
                                   err_msg=ea.message)
        assert_same_data(ea.data, eb.data, tol)
