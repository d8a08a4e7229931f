"""Every generated target against the golden vectors, and the C test harness.

A *target* is one way of evaluating the generated functions: the numpy modules, the
scalar kernels (plain Python, or compiled with numba by the caller), and the C99 library
through the generated harness ``dualopt/_generated/dualopt_generated_test.c``
(:func:`render_harness`), a self-contained C99 program holding the golden vectors that
exits 0 when every function reproduces them within :data:`BOUND`.

The error of a target at a golden case is :func:`derive.golden.scaled_error`:
``|got - want| / (|f| + sum_i |x_i df/dx_i|)``.  :data:`BOUND` is the bound every target
states: about 45,000 units of roundoff, far above what a different order of the same
operations costs and far below what a changed formula costs.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import types
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import golden as G
from .codegen import Func, Module, c_name, kernel_name

__all__ = ["BOUND", "TARGETS", "FuncResult", "load_module", "results", "numpy_evaluator",
           "scalar_evaluator", "numpy_results", "scalar_results", "numba_lookup", "numba_results",
           "render_harness", "render_evaluator", "c_evaluations", "run_harness", "C_FLAGS", "format_table"]

#: The bound each target states on the scaled error (see the module docstring).
BOUND = 1e-11
#: The targets, in the order they are reported.
TARGETS = ("numpy", "kernels", "numba", "c99")
#: Flags the harness must compile with (tests/test_golden.py, ``python -m derive --check``).
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
HARNESS = "dualopt_generated_test"


@dataclass(frozen=True)
class FuncResult:
    """How one target reproduces the golden vectors of one function."""

    target: str
    topic: str
    func: str
    n: int
    max_error: float  # scaled error (G.scaled_error), what BOUND applies to
    max_relative: float  # |got - want| / |want| (G.relative_error), for the reader
    worst: str  # label of the case with the largest scaled error
    worst_inputs: tuple[float, ...]

    @property
    def ok(self) -> bool:
        return self.max_error <= BOUND


def load_module(text: str, name: str) -> types.ModuleType:
    """Execute generated Python ``text`` as a fresh module (not entered in ``sys.modules``)."""
    mod = types.ModuleType(name)
    exec(compile(text, f"<derive: {name}>", "exec"), mod.__dict__)  # noqa: S102  (our own output)
    return mod


def _result(target: str, topic: str, func: str, cases: list[G.Case], got: np.ndarray) -> FuncResult:
    want, scale = G.want_arrays(cases)
    err = G.scaled_error(got, want, scale).max(axis=1)
    rel = G.relative_error(got, want).max(axis=1)
    i = int(np.argmax(err))
    return FuncResult(target, topic, func, len(cases), float(err[i]), float(rel.max()),
                      cases[i].label, cases[i].inputs)


def _as_matrix(out, f: Func, n: int) -> np.ndarray:
    if f.kind == "tuple":
        return np.stack([np.broadcast_to(np.asarray(o, dtype=float), (n,)) for o in out], axis=-1)
    out = np.asarray(out, dtype=float)
    return out.reshape(n, -1)


def results(mod: Module, gold: G.Golden, evaluate: Callable[[Func, np.ndarray], np.ndarray],
            target: str) -> list[FuncResult]:
    """One :class:`FuncResult` per function of ``mod`` with golden cases.

    ``evaluate(f, inputs)`` maps the ``(n, n_args)`` inputs to ``(n, n_outputs)`` outputs.
    """
    res = []
    by = gold.by_func()
    for f in mod.funcs:
        cs = by.get(f.name, [])
        if cs:
            got = evaluate(f, np.array([c.inputs for c in cs], dtype=np.float64))
            res.append(_result(target, mod.name, f.name, cs, got))
    return res


def numpy_evaluator(module: types.ModuleType) -> Callable[[Func, np.ndarray], np.ndarray]:
    """Evaluate with the numpy ``module``: one call on the whole batch."""

    def evaluate(f: Func, x: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return _as_matrix(getattr(module, f.name)(*x.T), f, len(x))

    return evaluate


def scalar_evaluator(mod: Module, lookup: Callable[[str], Callable]
                     ) -> Callable[[Func, np.ndarray], np.ndarray]:
    """Evaluate with the kernel ``lookup(kernel_name)``: one call per point, floats in and out.

    A ``ZeroDivisionError`` (plain CPython) counts as NaN, an infinite error.
    """

    def evaluate(f: Func, x: np.ndarray) -> np.ndarray:
        fn = lookup(kernel_name(mod, f))
        got = np.empty((len(x), len(f.exprs)))
        for i, row in enumerate(x):
            try:
                out = fn(*map(float, row))
            except ZeroDivisionError:
                out = (math.nan,) * len(f.exprs)
            got[i] = out if isinstance(out, tuple) else (out,)
        return got

    return evaluate


def numpy_results(mod: Module, gold: G.Golden, module: types.ModuleType,
                  target: str = "numpy") -> list[FuncResult]:
    """Each function of the numpy ``module`` on the whole batch of its golden inputs."""
    return results(mod, gold, numpy_evaluator(module), target)


def scalar_results(mod: Module, gold: G.Golden, lookup: Callable[[str], Callable],
                   target: str) -> list[FuncResult]:
    """Each kernel ``lookup(kernel_name)`` called once per golden input."""
    return results(mod, gold, scalar_evaluator(mod, lookup), target)


def numba_lookup(kernels_text: str) -> Callable[[str], Callable]:
    """The kernels of ``kernels_text`` (generated ``kernels.py``) compiled as the compiled engine does.

    Options as :mod:`dualopt.compiled` jits them (``error_model="numpy"``, ``nogil``); the
    helpers are compiled first, in a fresh module namespace, so nothing of the engine is
    reused.  Each kernel is compiled on its first lookup (about 0.2 s each).
    """
    import numba

    jit = numba.njit(error_model="numpy", nogil=True)
    ns = load_module(kernels_text, "dualopt._generated.kernels (numba)")
    for h in ns.HELPERS:
        setattr(ns, h, jit(getattr(ns, h)))
    return lambda name: jit(getattr(ns, name))


def numba_results(mods: list[Module], golds: dict[str, G.Golden], kernels_text: str,
                  target: str = "numba") -> list[FuncResult]:
    """Every kernel of ``mods`` compiled with numba (:func:`numba_lookup`) against ``golds``."""
    lookup = numba_lookup(kernels_text)
    out = []
    for m in mods:
        if m.name in golds:
            out += scalar_results(m, golds[m.name], lookup, target)
    return out


# --------------------------------------------------------------------------- C harness


def _c_double(v: str | float) -> str:
    x = float(v)
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(x)


def _c_array(name: str, values: list[str], per_line: int = 4) -> list[str]:
    out = [f"static const double {name}[] = {{"]
    for i in range(0, len(values), per_line):
        out.append("    " + ", ".join(values[i:i + per_line]) + ",")
    out.append("};")
    return out


def _c_call(m: Module, f: Func, ident: str) -> list[str]:
    """``call_IDENT(x, out)``: the function with its inputs in ``x[]`` and outputs in ``out[]``."""
    args = ", ".join(f"x[{i}]" for i in range(len(f.args)))
    body = (f"    out[0] = {c_name(m, f)}({args});" if f.kind == "scalar"
            else f"    {c_name(m, f)}({args}, out);")
    return [f"static void call_{ident}(const double *x, double *out) {{", body, "}"]


def render_evaluator(mods: list[Module], stem: str) -> str:
    """C99 program evaluating any function of ``stem.h`` at points read from stdin.

    Input: per request a line ``K N`` (``K``: the function's index in ``mods`` order, ``N``:
    points) then ``N * nin`` numbers; output: ``N * nout`` numbers, ``%.17g`` (exact round
    trip).  Used to measure the C target on points that are not in the harness
    (derive/golden_accuracy.py); not committed.
    """
    funcs = [(m, f) for m in mods for f in m.funcs]
    lines = ["#include <stdio.h>", "#include <stdlib.h>", "", f'#include "{stem}.h"', "",
             "typedef void (*call_fn)(const double *x, double *out);", ""]
    for k, (m, f) in enumerate(funcs):
        lines += _c_call(m, f, str(k))
    nmax = max((len(f.exprs) for _, f in funcs), default=1)
    lines += ["static const call_fn CALL[] = {" + ", ".join(f"call_{k}" for k in range(len(funcs))) + "};",
              "static const int NIN[] = {" + ", ".join(str(len(f.args)) for _, f in funcs) + "};",
              "static const int NOUT[] = {" + ", ".join(str(len(f.exprs)) for _, f in funcs) + "};",
              "",
              "int main(void) {",
              "    int k, n, i, j;",
              "    while (scanf(\"%d %d\", &k, &n) == 2) {",
              "        for (i = 0; i < n; ++i) {",
              f"            double x[{max((len(f.args) for _, f in funcs), default=1)}], out[{nmax}];",
              "            for (j = 0; j < NIN[k]; ++j) {",
              "                if (scanf(\"%lf\", &x[j]) != 1) {",
              "                    return EXIT_FAILURE;",
              "                }",
              "            }",
              "            CALL[k](x, out);",
              "            for (j = 0; j < NOUT[k]; ++j) {",
              "                printf(\"%.17g\\n\", out[j]);",
              "            }",
              "        }",
              "    }",
              "    return EXIT_SUCCESS;",
              "}",
              ""]
    return "\n".join(lines)


def _c_compiler() -> str | None:
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def c_evaluations(c_source: str, header: str, stem: str, mods: list[Module],
                  requests: list[tuple[str, str, np.ndarray]]) -> dict[tuple[str, str], np.ndarray] | None:
    """Outputs of the C99 code at ``requests`` (``(topic, function, (n, nin) inputs)``), one program run.

    ``None`` when no C compiler is found.  Compiled with the strict flags and ``-O2``.
    """
    cc = _c_compiler()
    if not cc:
        return None
    index = {(m.name, f.name): (k, len(f.exprs)) for k, (m, f) in enumerate((m, f) for m in mods for f in m.funcs)}
    stdin = []
    for topic, func, x in requests:
        stdin.append(f"{index[(topic, func)][0]} {len(x)}")
        stdin += [" ".join(repr(float(v)) for v in row) for row in x]
    with tempfile.TemporaryDirectory(prefix="derive-c-") as d:
        dp = Path(d)
        (dp / f"{stem}.c").write_text(c_source, encoding="utf-8")
        (dp / f"{stem}.h").write_text(header, encoding="utf-8")
        (dp / "evaluate.c").write_text(render_evaluator(mods, stem), encoding="utf-8")
        exe = dp / "evaluate"
        subprocess.run([cc, *C_FLAGS, "-O2", f"-I{dp}", str(dp / "evaluate.c"), str(dp / f"{stem}.c"), "-o",
                        str(exe), "-lm"], capture_output=True, text=True, timeout=300, check=True)
        r = subprocess.run([str(exe)], input="\n".join(stdin) + "\n", capture_output=True, text=True,
                           timeout=300, check=True)
    values = iter(r.stdout.split())
    out = {}
    for topic, func, x in requests:
        nout = index[(topic, func)][1]
        out[(topic, func)] = np.array([float(next(values)) for _ in range(len(x) * nout)]).reshape(len(x), nout)
    return out


def render_harness(mods: list[Module], golds: dict[str, G.Golden], stem: str) -> str:
    """C99 program checking every function of ``stem.h`` against the golden vectors.

    ``./a.out [bound]`` prints one line per function (name, cases, max scaled error,
    worst case) and a final ``PASS`` or ``FAIL`` line; the exit status is 0 on pass.
    """
    lines = [
        f"// Generated by derive.golden_check.render_harness -- DO NOT EDIT.",
        "// Regenerate with `python -m derive --write`; `python -m derive --check` verifies.",
        "//",
        f"// Test harness of {stem}.c against the golden vectors of dualopt/_generated/golden/.",
        "// Build and run on any C99 target (steps: docs/golden.md):",
        f"//     cc -std=c99 -O2 {HARNESS}.c {stem}.c -lm -o {HARNESS} && ./{HARNESS}",
        "// Error of a result: |got - want| / scale, scale = |f| + sum_i |x_i df/dx_i| at the",
        "// case; exact values (infinities, zeros with scale 0) must be met exactly.",
        "",
        "#include <math.h>",
        "#include <stdio.h>",
        "#include <stdlib.h>",
        "",
        f'#include "{stem}.h"',
        "",
        f"#define DEFAULT_BOUND {BOUND!r}",
        "",
        "typedef void (*call_fn)(const double *x, double *out);",
        "",
        "struct golden {",
        "    const char *name;",
        "    int n, nin, nout;",
        "    const double *in, *want, *scale;",
        "    const char *const *labels;",
        "    call_fn call;",
        "};",
        "",
        "static double scaled_error(double got, double want, double scale) {",
        "    if (got == want) {",
        "        return 0.0;",
        "    }",
        "    if (isnan(got) || isinf(want) || isinf(scale) || scale == 0.0) {",
        "        return INFINITY;",
        "    }",
        "    return fabs(got - want) / scale;",
        "}",
        "",
        "static double relative_error(double got, double want) {",
        "    return got == want ? 0.0 : fabs(got - want) / fabs(want);",
        "}",
        "",
    ]
    table = []
    for m in mods:
        g = golds.get(m.name)
        if g is None:
            continue
        by = g.by_func()
        for f in m.funcs:
            cs = by.get(f.name, [])
            if not cs:
                continue
            ident = f"{m.name}_{f.name}"
            lines += _c_call(m, f, ident)
            lines += _c_array(f"in_{ident}", [_c_double(v) for c in cs for v in c.inputs],
                              len(f.args))
            lines += _c_array(f"want_{ident}", [_c_double(v) for c in cs for v in c.values])
            lines += _c_array(f"scale_{ident}", [_c_double(v) for c in cs for v in c.scales])
            lines.append(f"static const char *const labels_{ident}[] = {{")
            for i in range(0, len(cs), 6):
                lines.append("    " + ", ".join(f'"{c.label}"' for c in cs[i:i + 6]) + ",")
            lines.append("};")
            lines.append("")
            table.append(
                f'    {{"{m.name}.{f.name}", {len(cs)}, {len(f.args)}, {len(f.exprs)}, '
                f"in_{ident}, want_{ident}, scale_{ident}, labels_{ident}, call_{ident}}},"
            )
    nmax = max((len(f.exprs) for m in mods for f in m.funcs), default=1)
    lines += ["static const struct golden GOLDEN[] = {"] + table + ["};", ""]
    lines += [
        "int main(int argc, char **argv) {",
        "    double bound = argc > 1 ? strtod(argv[1], NULL) : DEFAULT_BOUND;",
        "    size_t k;",
        "    int failed = 0;",
        "    for (k = 0; k < sizeof GOLDEN / sizeof GOLDEN[0]; ++k) {",
        "        const struct golden *g = &GOLDEN[k];",
        "        double worst = 0.0, worst_rel = 0.0;",
        "        int i, j, iworst = 0;",
        "        for (i = 0; i < g->n; ++i) {",
        f"            double out[{nmax}];",
        "            g->call(g->in + (size_t)i * (size_t)g->nin, out);",
        "            for (j = 0; j < g->nout; ++j) {",
        "                size_t at = (size_t)i * (size_t)g->nout + (size_t)j;",
        "                double e = scaled_error(out[j], g->want[at], g->scale[at]);",
        "                double r = relative_error(out[j], g->want[at]);",
        "                if (!(r <= worst_rel)) {",
        "                    worst_rel = r;",
        "                }",
        "                if (!(e <= worst)) {",
        "                    worst = e;",
        "                    iworst = i;",
        "                }",
        "            }",
        "        }",
        "        if (!(worst <= bound)) {",
        "            failed = 1;",
        "        }",
        '        printf("%s %d %.3e %.3e %s\\n", g->name, g->n, worst, worst_rel, g->labels[iworst]);',
        "    }",
        '    printf("%s\\n", failed ? "FAIL" : "PASS");',
        "    return failed ? EXIT_FAILURE : EXIT_SUCCESS;",
        "}",
        "",
    ]
    return "\n".join(lines)


def run_harness(c_source: str, header: str, harness: str, stem: str,
                golds: dict[str, G.Golden], compiler: str | None = None,
                extra_flags: tuple[str, ...] = ("-O2",)) -> tuple[list[FuncResult] | None, str]:
    """Compile ``harness`` with ``c_source`` (strict C99 flags) in a temporary folder and run it.

    Returns ``(results, message)``; ``results`` is ``None`` when no C compiler is found
    (``message`` says so) or compilation fails (``message`` is the compiler's output).
    """
    cc = compiler or _c_compiler()
    if not cc:
        return None, "no C compiler (gcc/cc) found"
    with tempfile.TemporaryDirectory(prefix="derive-c-") as d:
        dp = Path(d)
        (dp / f"{stem}.c").write_text(c_source, encoding="utf-8")
        (dp / f"{stem}.h").write_text(header, encoding="utf-8")
        (dp / f"{HARNESS}.c").write_text(harness, encoding="utf-8")
        exe = dp / HARNESS
        cmd = [cc, *C_FLAGS, *extra_flags, f"-I{dp}", str(dp / f"{HARNESS}.c"),
               str(dp / f"{stem}.c"), "-o", str(exe), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            return None, f"compilation failed: {' '.join(cmd[:7])} ...\n{r.stderr}"
        r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    return parse_harness_output(r.stdout, golds), r.stdout


def parse_harness_output(stdout: str, golds: dict[str, G.Golden]) -> list[FuncResult]:
    """The per-function lines the harness prints, as :class:`FuncResult` (target ``c99``)."""
    res = []
    for ln in stdout.splitlines():
        parts = ln.split()
        if len(parts) != 5 or "." not in parts[0]:
            continue
        topic, func = parts[0].split(".", 1)
        cs = {c.label: c for c in golds[topic].cases if c.func == func}
        worst = cs.get(parts[4])
        res.append(FuncResult("c99", topic, func, int(parts[1]), float(parts[2]),
                              float(parts[3]), parts[4], worst.inputs if worst else ()))
    return res


def format_table(results: list[FuncResult], only_failing: bool = True) -> str:
    """Plain-text table: target, function, max scaled error, worst case and its inputs."""
    rows = [r for r in results if not (only_failing and r.ok)]
    if not rows:
        return ""
    out = [f"{'target':<18} {'function':<40} {'scaled':>9} {'relative':>9}  worst case (inputs)"]
    for r in rows:
        ins = " ".join(f"{x:.17g}" for x in r.worst_inputs)
        out.append(f"{r.target:<18} {r.topic + '.' + r.func:<40} {r.max_error:>9.2e} "
                   f"{r.max_relative:>9.2e}  {r.worst} ({ins})")
    return "\n".join(out) + "\n"
