"""Elementwise primitives: one source for the batched and the compiled decision code.

The decision logic of the laws (the bracketing solvers, the bracket check,
the candidate rule of the global minimiser, the round-off rule, the
lambda = 0 / degenerate-bracket / fallback / u_max rules, the box rule of the
quadratic laws, the A3 guard) is written once, in
:mod:`dualopt.solver` and :mod:`dualopt.decision`, as *elementwise* code: it
uses arithmetic, ``np.abs``, ``np.sign``, ``np.isfinite`` and the primitives
of this module, and never a masked assignment, a ``.copy()`` or a shape.

* Run as Python, the primitives are numpy's (``where`` is ``np.where``, ...)
  and every argument is a ``(R,)`` array: one call decides a whole batch.
  That is the numpy engine, the readable reference.
* :func:`compile_scalar` re-binds the same functions' global names to the
  scalar forms below and compiles them with numba: every argument is then a
  float, and the compiled engine calls them inside its loop, one run at a
  time.

So there is one definition of each rule and two ways of running it, not two
copies. The scalar forms are trivially the scalar meaning of the numpy ones
(``np.where(c, a, b)`` on 0-d input is ``a if c else b``).
"""

from __future__ import annotations

import math
import types

import numpy as np

__all__ = ["where", "land", "lor", "lnot", "anyof", "clip", "finite_or_zero", "column", "set_column", "entry",
           "set_entry", "row", "rowdot", "ncols", "nan_columns", "take_rows", "put_rows", "rows_of", "take", "put_at",
           "stacked_count", "stacked_rows", "stacked_left", "stacked_right", "unstack", "stacked_block",
           "stacked_entry", "stacked_set_entry", "stacked_any", "stacked_index", "stacked_work", "columns_from",
           "SCALAR_FORMS", "compile_scalar"]

# --------------------------------------------------------------- batched (numpy) forms
where = np.where
land = np.logical_and
lor = np.logical_or
lnot = np.logical_not


def anyof(mask) -> bool:
    """Whether any element is set (a scalar bool is its own answer)."""
    return bool(np.any(mask))


clip = np.clip
#: NaN -> 0 and +-inf -> +-max float, as ``np.nan_to_num``.
finite_or_zero = np.nan_to_num


def column(C, j):
    """Entry ``j`` of every run: ``C[:, j]`` of a ``(R, K)`` array."""
    return C[:, j]


def set_column(C, j, v):
    """``C[:, j] = v`` (a fresh output array; compiled: ``C[j] = v``)."""
    C[:, j] = v


def entry(P, i, j):
    """``P[:, i, j]`` of every run's matrix (compiled: ``P[i, j]``)."""
    return P[:, i, j]


def set_entry(P, i, j, v):
    """``P[:, i, j] = v`` (compiled: ``P[i, j] = v``)."""
    P[:, i, j] = v


def row(P, i):
    """Row ``i`` of every run's matrix, ``(R, p)`` (compiled: ``P[i]``)."""
    return P[:, i, :]


def rowdot(x, y):
    """Per run ``sum_i x_i y_i`` over the last axis (numpy's einsum order; compiled: the same order)."""
    return np.einsum("rp,rp->r", x, y)


def ncols(C):
    """How many entries each run has: ``C.shape[-1]`` of a ``(R, K)`` array (compiled: ``len(C)``)."""
    return C.shape[-1]


def nan_columns(like, K):
    """A fresh ``(R, K)`` array of NaN, one row per run of ``like`` (R,) (compiled: ``np.full(K, nan)``)."""
    return np.full(np.shape(like) + (K,), np.nan)


def take_rows(mask, C):
    """The rows of the runs ``mask`` marks, ``C[mask]`` of a ``(R, K)`` array (compiled: ``C``, the one run's
    row): a batch then computes something only for the runs that need it."""
    C = np.asarray(C)
    if np.shape(mask) == C.shape[:-1]:
        return C[mask]
    shape = np.broadcast_shapes(np.shape(mask), C.shape[:-1])
    return np.broadcast_to(C, shape + C.shape[-1:])[np.broadcast_to(mask, shape)]


def put_rows(mask, V, like):
    """The inverse of :func:`take_rows`: a ``(R, K)`` array (R of ``mask`` and ``like``, K of ``V``) with
    ``V``'s rows where ``mask`` is set and NaN elsewhere (compiled: ``V`` where the run is marked, else NaN)."""
    shape = np.broadcast_shapes(np.shape(mask), np.shape(like))
    out = np.full(shape + V.shape[-1:], np.nan)
    out[np.broadcast_to(mask, shape)] = V
    return out


def rows_of(mask):
    """The numbers of the runs ``mask`` (R,) marks, ``np.flatnonzero(mask)`` (compiled: 0, the one run).

    With :func:`take` and :func:`put_at` a batch iterates on the runs still active only (a loop whose
    runs finish at different steps), where the compiled engine iterates on its one run."""
    return np.flatnonzero(mask)


def take(mask, x):
    """The entries of the runs ``mask`` (R,) marks, ``x[mask]`` (x broadcast to R; compiled: ``x``, the
    one run's value -- only called where the run is marked, or its value is not used)."""
    if np.shape(x) == np.shape(mask):
        return x[mask]
    return np.broadcast_to(x, np.shape(mask))[mask]


def put_at(into, at, mask, v):
    """``into`` (R,) with ``v``'s marked entries written at their runs: ``into[at[mask]] = v[mask]`` on a
    fresh copy, where ``at`` (from :func:`rows_of`) numbers the runs of ``v`` (compiled: ``v`` if ``mask``,
    else ``into``)."""
    out = np.array(into, dtype=float)
    out[at[mask]] = v[mask]
    return out


def stacked_count(L):
    """How many passes :func:`stacked_left` needs for L intervals per run: 1, the L intervals of all R runs
    as one batch of R L (compiled: L, one interval per pass).

    ``for t in range(stacked_count(L))`` with :func:`stacked_rows`, :func:`stacked_left` /
    :func:`stacked_right` and :func:`unstack` solves L independent problems per run in one batched pass
    (a batch's cost is mostly its number of numpy calls) and one after the other on the compiled engine."""
    return 1


def stacked_rows(C, L):
    """Each run's row of ``C`` (R, K) once per interval, (R L, K), run after run (compiled: ``C``)."""
    return np.repeat(C, L, axis=0)


def stacked_left(cuts, L, t):
    """The left ends ``cuts[:, :L]`` of the L intervals of every run, flattened run after run (R L,)
    (compiled: ``cuts[t]``)."""
    return cuts[:, :L].reshape(-1)


def stacked_right(cuts, L, t):
    """The right ends ``cuts[:, 1:L+1]``, flattened as :func:`stacked_left` (compiled: ``cuts[t + 1]``)."""
    return cuts[:, 1:L + 1].reshape(-1)


def unstack(out, L, t, v):
    """``out[:, :L] = v`` of the stacked values (R L,) (compiled: ``out[t] = v``)."""
    out[:, :L] = v.reshape(-1, L)


def stacked_block(P, L, t):
    """The first L rows of every run's matrix ``P`` (R, L', q) as one stack of R L rows (R L, q), run after
    run (compiled: ``P[t]``, row t of the one run's matrix): a row-wise computation then takes one pass for
    all the rows of a batch, with the row entries as its columns."""
    return P[:, :L, :].reshape(-1, P.shape[-1])


def stacked_entry(P, L, t, i):
    """Entry i of the first L rows of every run's matrix, flattened as :func:`stacked_block` (R L,)
    (compiled: ``P[t, i]``)."""
    return P[:, :L, i].reshape(-1)


def stacked_set_entry(P, L, t, i, v):
    """``P[:, :L, i] = v`` of the stacked values (R L,) (compiled: ``P[t, i] = v``)."""
    P[:, :L, i] = np.asarray(v).reshape(-1, L)


def stacked_any(flags, L):
    """Whether any of each run's L stacked flags (R L,) is set, (R,) (compiled: the pass's flag itself --
    the caller's loop over the L passes accumulates it with :func:`lor`)."""
    return np.asarray(flags).reshape(-1, L).any(axis=1)


def stacked_index(like, L, t):
    """Which pass each stacked value belongs to: ``0, 1, .., L - 1`` for every run of ``like`` (R,), (R L,)
    (compiled: ``t``)."""
    return np.tile(np.arange(L), np.shape(like)[0])


def stacked_work(A, like, L):
    """The first R L rows of a work array ``A``, R that of ``like`` (R, ...): what a stack of L passes per run
    uses of a work array made for more (compiled: ``A``, the one run's)."""
    return A[: np.shape(like)[0] * L]


def columns_from(C, j):
    """The entries from ``j`` on of every run, ``C[:, j:]`` (a view; compiled: ``C[j:]``)."""
    return C[:, j:]


# --------------------------------------------------------------- scalar forms (numba source)
def _where_s(c, a, b):
    return a if c else b


def _land_s(a, b):
    return a and b


def _lor_s(a, b):
    return a or b


def _lnot_s(a):
    return not a


def _anyof_s(mask):
    return mask


def _clip_s(x, lo, hi):
    """``np.clip`` on scalars (NaN propagates)."""
    if x != x:
        return x
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


def _finite_or_zero_s(x):
    if x != x:
        return 0.0
    if x == math.inf:
        return 1.7976931348623157e308
    if x == -math.inf:
        return -1.7976931348623157e308
    return x


def _column_s(C, j):
    return C[j]


def _set_column_s(C, j, v):
    C[j] = v


def _entry_s(P, i, j):
    return P[i, j]


def _set_entry_s(P, i, j, v):
    P[i, j] = v


def _row_s(P, i):
    return P[i]


def _rowdot_s(x, y):
    """``rowdot`` for one run: the even and odd terms summed in two lanes, then added -- the order numpy's
    einsum ``"rp,rp->r"`` uses (measured for p <= 7 on x86-64), so both engines agree to the last bit."""
    cnt = x.shape[0]
    s0 = 0.0
    s1 = 0.0
    for i in range(0, cnt - 1, 2):
        s0 += x[i] * y[i]
        s1 += x[i + 1] * y[i + 1]
    if cnt % 2 == 1:
        s0 += x[cnt - 1] * y[cnt - 1]
    return s0 + s1


def _ncols_s(C):
    return len(C)


def _nan_columns_s(like, K):
    return np.full(K, np.nan)


def _take_rows_s(mask, C):
    return C


def _put_rows_s(mask, V, like):
    return V if mask else np.full(V.shape[0], np.nan)


def _rows_of_s(mask):
    return 0


def _take_s(mask, x):
    return x


def _put_at_s(into, at, mask, v):
    return v if mask else into


def _stacked_count_s(L):
    return L


def _stacked_rows_s(C, L):
    return C


def _stacked_left_s(cuts, L, t):
    return cuts[t]


def _stacked_right_s(cuts, L, t):
    return cuts[t + 1]


def _unstack_s(out, L, t, v):
    out[t] = v


def _stacked_block_s(P, L, t):
    return P[t]


def _stacked_entry_s(P, L, t, i):
    return P[t, i]


def _stacked_set_entry_s(P, L, t, i, v):
    P[t, i] = v


def _stacked_any_s(flags, L):
    return flags


def _stacked_index_s(like, L, t):
    return t


def _stacked_work_s(A, like, L):
    return A


def _columns_from_s(C, j):
    return C[j:]


#: name -> scalar form, for :func:`compile_scalar`.
SCALAR_FORMS = {"where": _where_s, "land": _land_s, "lor": _lor_s, "lnot": _lnot_s, "anyof": _anyof_s,
                "clip": _clip_s, "finite_or_zero": _finite_or_zero_s, "column": _column_s,
                "set_column": _set_column_s, "entry": _entry_s, "set_entry": _set_entry_s, "row": _row_s,
                "rowdot": _rowdot_s, "ncols": _ncols_s, "nan_columns": _nan_columns_s,
                "take_rows": _take_rows_s, "put_rows": _put_rows_s, "rows_of": _rows_of_s,
                "take": _take_s, "put_at": _put_at_s, "stacked_count": _stacked_count_s,
                "stacked_rows": _stacked_rows_s, "stacked_left": _stacked_left_s, "stacked_right": _stacked_right_s,
                "unstack": _unstack_s, "stacked_block": _stacked_block_s, "stacked_entry": _stacked_entry_s,
                "stacked_set_entry": _stacked_set_entry_s, "stacked_any": _stacked_any_s,
                "stacked_index": _stacked_index_s,
                "stacked_work": _stacked_work_s, "columns_from": _columns_from_s}


def _rebind(fn, namespace: dict):
    """``fn`` with its global names looked up in ``namespace`` (same code object)."""
    return types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)


#: the scalar forms that take arrays: compiled, :func:`compile_scalar` has numba inline them into their callers
#: (in its IR, before typing) -- as functions of their own each call would count references to its array
#: arguments (atomic operations) and stay a call the optimiser cannot see through
INLINE = ("column", "set_column", "entry", "set_entry", "row", "rowdot", "ncols", "take_rows", "stacked_rows",
          "stacked_left", "stacked_right", "unstack", "stacked_block", "stacked_entry", "stacked_set_entry",
          "stacked_work", "columns_from")


def compile_scalar(functions: dict, jit, extra: dict | None = None, jit_inline=None, inline=()) -> dict:
    """Compile elementwise functions for scalars with numba.

    Parameters
    ----------
    functions : dict
        ``name -> function`` written with the primitives of this module. Each
        is compiled with its own module's globals, in which the primitives and
        every name of ``functions`` / ``extra`` are replaced by their compiled
        scalar forms (so the functions may call one another).
    jit : callable
        ``numba.njit(...)`` configured by the caller (cache, error model).
    extra : dict, optional
        Further ``name -> function`` to compile and bind (e.g. generated kernels).
    jit_inline : callable, optional
        ``numba.njit(..., inline="always")`` for the names in :data:`INLINE` and
        ``inline``: numba inlines those into their callers (without it, every
        function is compiled with ``jit``).
    inline : sequence of str
        Names of ``functions`` / ``extra`` to inline as well.

    Returns
    -------
    dict
        ``name -> numba dispatcher`` for the primitives, ``functions`` and ``extra``.
    """
    inline = set(INLINE) | set(inline)

    def jit_for(name):
        return jit_inline if jit_inline is not None and name in inline else jit

    compiled: dict = {name: jit_for(name)(f) for name, f in SCALAR_FORMS.items()}
    pending = dict(extra or {})
    pending.update(functions)
    namespaces = []
    for name, fn in pending.items():
        ns = dict(fn.__globals__)
        namespaces.append(ns)
        compiled[name] = jit_for(name)(_rebind(fn, ns))
    # numba resolves globals lazily (at the first call), so filling the namespaces now
    # lets every function see every other one's compiled form.
    for ns in namespaces:
        ns.update(compiled)
    return compiled
