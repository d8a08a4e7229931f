"""Metrics of closed-loop runs, vectorised over a batch: the one definition of each metric.

A run of a batch (``dualopt.simulate``) records ``N`` steps, of which run ``r`` keeps the first
``n_r = stop_index[r]`` (it stopped there when it diverged). Over those recorded steps:

* ``sum_sq_tracking_error`` :math:`= \\sum_{k} (y(k) - y^*(k))^2`;
* ``sum_sq_output`` :math:`= \\sum_{k} y(k)^2` (the accumulated index of Fig. 3.5);
* ``max_abs_u``, ``max_abs_y``: the largest :math:`|u|`, :math:`|y|`;
* ``rms_u`` :math:`= \\sqrt{\\frac{1}{n}\\sum_k u^2}`;
* ``final_param_error`` :math:`= \\|\\hat\\theta(n) - \\theta(n)\\|_2`;
* ``steps`` :math:`= n`.

A run with no recorded step (``n = 0``) measured nothing: its metrics are missing (NaN), not 0.
With ``partial = (k, ...)`` the sums are also given over the first ``min(n, k)`` steps
(``sum_sq_output@k``, ``sum_sq_tracking_error@k``): the loss of the same run over a shorter
horizon, so one run of ``N`` steps gives the losses at every ``k <= N`` (NaN for ``k > N``).
:func:`step_values` gives a recorded series' value at every step instead (``u#k``,
``theta_hat[1]#k``; NaN after the run stopped), for statistics over k that a sum does not keep.

The runs are grouped by their number of steps and each group is reduced in one numpy call per
metric; a reduction along the contiguous last axis sums each row as ``np.sum`` of that row alone,
so a run's metrics are the same, bit for bit, in a batch of any size
(:func:`dualopt.result.compute_metrics` is this function for one run).
"""

from __future__ import annotations

import numpy as np

#: the metrics of :func:`batch_metrics`, in table order
METRIC_NAMES = ("steps", "sum_sq_tracking_error", "final_param_error", "max_abs_u", "rms_u", "max_abs_y",
                "sum_sq_output")
#: the sums that :func:`batch_metrics` also gives over the first k steps (column ``NAME@k``)
PARTIAL_SUMS = ("sum_sq_output", "sum_sq_tracking_error")


#: the recorded series whose per-step values :func:`step_values` gives (a vector series by component: ``theta_hat[1]``)
STEP_SERIES = ("y", "y_ref", "u", "theta_hat", "theta_true")


def step_series(name: str) -> tuple[str, int | None]:
    """``(series, component)`` of a :func:`step_values` name: ``"u"`` -> ("u", None), ``"theta_hat[1]"`` -> ("theta_hat", 1).

    Raises ValueError for a series not in :data:`STEP_SERIES`, a vector series without its component
    or a scalar one with one.
    """
    base, bracket, rest = str(name).partition("[")
    component = None
    if bracket:
        if not (rest.endswith("]") and rest[:-1].isdigit()):
            raise ValueError(f"{name!r}: a component is written SERIES[j], j >= 0")
        component = int(rest[:-1])
    if base not in STEP_SERIES:
        raise ValueError(f"{name!r}: not a recorded series; known: {', '.join(STEP_SERIES)}")
    if (component is None) != (base in ("y", "y_ref", "u")):
        raise ValueError(f"{name!r}: " + ("give the component, e.g. theta_hat[1]" if component is None
                                          else "y, y_ref and u have no components"))
    return base, component


def step_name(name: str, k: int) -> str:
    """The column of series ``name``'s value at step ``k``: ``"name#k"``."""
    return f"{name}#{int(k)}"


def step_values(series: dict, stop_index, names, steps: int) -> dict[str, np.ndarray]:
    """The value of each series of ``names`` (:func:`step_series`) at every step 1..``steps``: one (R,) column each.

    Column ``name#k`` (:func:`step_name`) is the recorded value at step k (exactly: a copy, no
    arithmetic), NaN where the run had stopped (``k > stop_index[r]``) or the batch has fewer steps.
    """
    n = np.asarray(stop_index, dtype=np.int64)
    out: dict[str, np.ndarray] = {}
    for name in names:
        base, j = step_series(name)
        x = np.asarray(series[base], dtype=float)
        x = x if j is None else x[:, :, j]
        R, N = x.shape
        for k in range(1, int(steps) + 1):
            col = np.full(R, np.nan)
            if k <= N:
                kept = n.reshape(R) >= k
                col[kept] = x[kept, k - 1]
            out[step_name(name, k)] = col
    return out


def partial_name(metric: str, k: int) -> str:
    """The column of ``metric`` summed over the first ``k`` steps: ``"metric@k"``."""
    return f"{metric}@{int(k)}"


def _by_length(n: np.ndarray):
    """``(length, selection)`` for each distinct run length; the selection is a slice when all runs share it."""
    lengths = np.unique(n)
    if lengths.size == 1:
        yield int(lengths[0]), slice(None)
        return
    for length in lengths:
        yield int(length), np.flatnonzero(n == length)


def batch_metrics(series: dict, stop_index, partial=()) -> dict[str, np.ndarray]:
    """The metrics of every run of a batch (module docstring), one numpy pass per metric and run length.

    Parameters
    ----------
    series : dict of str -> ndarray
        ``y``, ``y_ref``, ``u`` of shape (R, N); ``theta_hat``, ``theta_true`` of shape (R, N, p).
    stop_index : array_like of int, shape (R,)
        Steps each run recorded (``0 <= n_r <= N``): its metrics use ``[:n_r]`` only.
    partial : iterable of int
        Steps ``k >= 1`` at which the sums of :data:`PARTIAL_SUMS` are also given.

    Returns
    -------
    dict of str -> ndarray
        One (R,) array per name of :data:`METRIC_NAMES` (``steps`` as integers) and per
        :func:`partial_name` of the partial sums.
    """
    # C order: each run's steps contiguous, so that a reduction along them is np.sum of that run alone
    # (the engines may store the series step-major; a strided reduction sums in another order)
    y = np.ascontiguousarray(series["y"], dtype=float)
    y_ref = np.ascontiguousarray(series["y_ref"], dtype=float)
    u = np.ascontiguousarray(series["u"], dtype=float)
    th = np.asarray(series["theta_hat"], dtype=float)
    tt = np.asarray(series["theta_true"], dtype=float)
    R, N = y.shape
    n = np.asarray(stop_index, dtype=np.int64).reshape(R)
    if np.any((n < 0) | (n > N)):
        raise ValueError(f"stop_index must lie in [0, {N}]")
    sq_err, sq_y, sq_u = (y - y_ref) ** 2, y * y, u * u
    out = {name: np.full(R, np.nan) for name in METRIC_NAMES[1:]}
    out["steps"] = n.copy()
    for length, sel in _by_length(n):
        if length == 0:  # stopped at step 0: its metrics are missing
            continue
        out["sum_sq_tracking_error"][sel] = sq_err[sel, :length].sum(axis=1)
        out["sum_sq_output"][sel] = sq_y[sel, :length].sum(axis=1)
        out["max_abs_u"][sel] = np.abs(u[sel, :length]).max(axis=1)
        out["max_abs_y"][sel] = np.abs(y[sel, :length]).max(axis=1)
        out["rms_u"][sel] = np.sqrt(sq_u[sel, :length].mean(axis=1))
        d = np.ascontiguousarray(th[sel, length - 1] - tt[sel, length - 1])
        out["final_param_error"][sel] = np.linalg.norm(d, axis=-1)
    sums = {"sum_sq_output": sq_y, "sum_sq_tracking_error": sq_err}
    for k in dict.fromkeys(int(k) for k in partial):
        if k < 1:
            raise ValueError(f"partial sums need steps k >= 1, got {k}")
        for name in PARTIAL_SUMS:
            col = np.full(R, np.nan)
            if k <= N:  # k > N: not a prefix of these runs
                for length, sel in _by_length(np.minimum(n, k)):
                    if length:
                        col[sel] = sums[name][sel, :length].sum(axis=1)
            out[partial_name(name, k)] = col
    return out
