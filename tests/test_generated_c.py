"""The C99 pair dualopt/_generated/dualopt_generated.{h,c} against the Python code."""

from __future__ import annotations

import ctypes
import importlib
import shutil
import subprocess

import numpy as np
import pytest

from derive import build
from derive.codegen import c_name
from derive.topics import derive_all

from test_generated import draw_inputs

GEN = build.ROOT / "dualopt" / "_generated"

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc not found: the C99 output is not compiled")


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("cgen")
    so = d / "libdualopt_generated.so"
    cmd = ["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
           "-pedantic", "-fPIC", "-shared", f"-I{GEN}", str(GEN / f"{build.C_STEM}.c"),
           "-o", str(so), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return ctypes.CDLL(str(so))


CASES = [(m, f) for m in derive_all() for f in m.funcs]


@pytest.mark.parametrize("m,f", CASES, ids=[f"{m.name}.{f.name}" for m, f in CASES])
def test_c_equals_python(lib, m, f):
    fn = getattr(lib, c_name(m, f))
    nargs = len(f.args)
    nout = len(f.exprs)
    if f.kind == "scalar":
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_double] * nargs
    else:
        fn.restype = None
        fn.argtypes = [ctypes.c_double] * nargs + [ctypes.POINTER(ctypes.c_double)]
    py = getattr(importlib.import_module(f"dualopt._generated.{m.name}"), f.name)
    rng = np.random.default_rng(101)
    names = [a.name for a in f.args]
    n = 200
    x = draw_inputs(rng, names, n)
    if f.name.startswith(("plant_model", "padilla")):
        x["lam"] = x["lam"] / 3.0
    want = py(*[x[k] for k in names])
    if f.kind == "scalar":
        want = np.asarray(want)[:, None]
    elif f.kind == "tuple":
        want = np.stack(want, axis=-1)
    got = np.empty((n, nout))
    buf = (ctypes.c_double * nout)()
    for i in range(n):
        a = [float(x[k][i]) for k in names]
        if f.kind == "scalar":
            got[i, 0] = fn(*a)
        else:
            fn(*a, buf)
            got[i] = list(buf)
    both_inf = np.isinf(want) & (got == want)
    err = np.abs(got - want)
    ok = both_inf | (err <= 1e-14 * np.abs(want)) | (err == 0)
    assert ok.all(), (m.name, f.name, np.max(err / np.maximum(np.abs(want), 1e-300)))
