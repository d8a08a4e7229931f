"""The scalar kernels dualopt/_generated/kernels.py against the numpy modules.

The kernels are plain Python (no numpy, no numba needed): every derived
function is evaluated at random points of its domain, one scalar call per
point, and compared with the generated numpy function on the whole batch
(relative 1e-14; both back ends evaluate the same common subexpressions in
the same order).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import math

import numpy as np
import pytest

from derive import build
from derive.codegen import kernel_name
from derive.topics import derive_all
from dualopt._generated import kernels

from test_generated import draw_inputs

CASES = [(m, f) for m in derive_all() for f in m.funcs]


def _want(m, f, x, names):
    py = getattr(importlib.import_module(f"dualopt._generated.{m.name}"), f.name)
    want = py(*[x[k] for k in names])
    if f.kind == "scalar":
        return np.asarray(want)[:, None]
    if f.kind == "tuple":
        return np.stack(want, axis=-1)
    return np.asarray(want)


@pytest.mark.parametrize("m,f", CASES, ids=[f"{m.name}.{f.name}" for m, f in CASES])
def test_kernel_equals_numpy(m, f):
    fn = getattr(kernels, kernel_name(m, f))
    rng = np.random.default_rng(2024)
    names = [a.name for a in f.args]
    n = 200
    x = draw_inputs(rng, names, n)
    if f.name.startswith(("plant_model", "padilla")):
        x["lam"] = x["lam"] / 3.0
    want = _want(m, f, x, names)
    got = np.empty_like(want)
    for i in range(n):
        out = fn(*[float(x[k][i]) for k in names])
        if f.kind == "scalar":
            assert isinstance(out, float), (m.name, f.name, type(out))
            got[i, 0] = out
        else:
            assert isinstance(out, tuple) and len(out) == len(f.exprs)
            assert all(isinstance(v, float) for v in out)
            got[i] = out
    both_inf = np.isinf(want) & (got == want)
    err = np.abs(got - want)
    ok = both_inf | (err <= 1e-14 * np.abs(want)) | (err == 0)
    assert ok.all(), (m.name, f.name, np.max(err / np.maximum(np.abs(want), 1e-300)))


def test_kernel_special_values_match_numpy():
    """alpha = 0 (u_l = inf), u_c = 0 (signed -> 0), lam = 0: the guarded branches."""
    from dualopt._generated import dual_ls, dual_projection

    pts = [(1.0, 0.5, 0.0, 1.0, 2.0), (1.0, 0.0, 0.1, 1.0, 2.0), (-0.7, 0.3, 0.0, 0.0, 1.5),
           (0.5, -2.0, 0.1, 0.0, 3.0), (2.0, 1.0, 1e-3, 50.0, 1.0)]
    for p in pts:
        want = [float(v) for v in dual_projection.bounds(*p)]
        got = list(kernels.dual_projection_bounds(*p))
        assert got == want, (p, got, want)
    for p in [(1.0, 0.5, 0.0, 1.0, 2.0, 0.3, 0.5), (1.0, 0.5, 0.1, 0.0, 2.0, 0.0, 0.5),
              (0.8, -0.2, 0.0, 0.0, 1.0, 0.1, 0.2)]:
        want = [float(v) for v in dual_ls.bounds(*p)]
        got = list(kernels.dual_ls_bounds(*p))
        assert got == want, (p, got, want)
    assert math.isinf(kernels._ratio_inf(1.0, 0.0)) and kernels._ratio_inf(0.0, 0.0) == 0.0
    assert kernels._signed(0.0, math.inf) == 0.0 and kernels._signed(-2.0, 3.0) == -3.0
    assert math.isnan(kernels._maximum(math.nan, 0.0)) and math.isnan(kernels._maximum(0.0, math.nan))


def test_kernels_are_plain_python():
    """Only ``math`` is imported; no numpy names appear in the source."""
    src = inspect.getsource(kernels)
    tree = ast.parse(src)
    imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    mods = sorted({a.name for n in imports if isinstance(n, ast.Import) for a in n.names}
                  | {n.module for n in imports if isinstance(n, ast.ImportFrom)})
    assert mods == ["__future__", "math"], mods
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert not names & {"numpy", "np"}, names & {"numpy", "np"}
    assert set(kernels.KERNELS.values()) == set(kernels.__all__)
    assert len(kernels.__all__) == len(CASES)


def test_kernels_in_check_set(derived_files):
    # determinism of the whole derivation is tests/test_derive.py's
    assert f"{build.GEN_DIR}/{build.KERNELS}.py" in derived_files
