"""Measured floating-point accuracy of the generated numpy functions -> derive/ACCURACY.md.

Per function: the max and the 99th percentile of the error in ULPs (``|got - want| /
ulp(want)``, ``want`` the high-precision value of the symbolic expression) over the golden
vectors and over a larger seeded random sample (:data:`N_SAMPLE` points per function from
the declared ranges), and the largest relative error.  Functions that lose more than
1e-10 relative are listed with the case and whether the loss is the problem's own
conditioning (the scaled error of :func:`derive.golden.scaled_error` stays at rounding
level) or the formula's.  Functions emitted in a better-conditioned form
(:data:`derive.golden_conditioning.REWRITTEN`) are measured before and after.

The table is computed at ``python -m derive --write`` (a few seconds of mpmath) and only
when its header no longer matches the derivation: ``--check`` compares the header's hashes
(:func:`stale_reason`), never the numbers.
"""

from __future__ import annotations

import hashlib
import math
import re
import types
from pathlib import Path

import numpy as np

from . import golden as G
from .codegen import Func, Module, render_python
from .golden_check import load_module, numpy_evaluator
from .golden_conditioning import REWRITTEN

__all__ = ["N_SAMPLE", "LOSS", "render", "stale_reason", "fingerprint", "measure"]

#: Random points per function on top of the golden vectors.
N_SAMPLE = 400
SAMPLE_SEED = 2020
#: Relative error above which a function is listed (the issue's 1e-10).
LOSS = 1e-10
DOC = "derive/ACCURACY.md"
_FP_LINE = "<!-- derivation fingerprint: "


def fingerprint(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden]) -> str:
    """sha256 of what the table depends on: the numpy code of ``mods`` and their golden
    vectors (version lines dropped), the sample size and seeds, and this module's source
    (so a change of the measurement or of the layout remeasures)."""
    h = hashlib.sha256(f"{N_SAMPLE} {SAMPLE_SEED} {LOSS}\n".encode())
    h.update(Path(__file__).read_bytes())
    for m in mods:
        for text in (code[m.name], G.render(golds[m.name]) if m.name in golds else "missing"):
            h.update("\n".join(ln for ln in text.splitlines()
                               if not G.VERSION_LINE.match(ln)).encode() + b"\n")
    return h.hexdigest()


def stale_reason(committed: str | None, fp: str) -> str | None:
    """``None`` when the committed table was measured on this derivation and code."""
    if not committed:
        return "missing"
    m = re.search(re.escape(_FP_LINE) + r"([0-9a-f]{64})", committed)
    if not m:
        return "no fingerprint line"
    return None if m.group(1) == fp else "derivation or code changed since it was measured"


def _sample_cases(mod: Module, f: Func) -> list[G.Case]:
    names = [a.name for a in f.args]
    rng = np.random.default_rng([SAMPLE_SEED, *G._seed(mod.name, f.name)[1:]])
    x = G.draw_inputs(rng, names, N_SAMPLE, func=f.name)
    out = []
    for i in range(N_SAMPLE):
        point = tuple(float(x[n][i]) for n in names)
        try:
            vals = G.hp_values(f, point)
        except G.NotReal:
            continue
        out.append(G.Case(f.name, f"sample-{i}", point, tuple(G._fmt(v, G.DIGITS) for v in vals)))
    return out


def _ulps(got: np.ndarray, cases: list[G.Case]) -> np.ndarray:
    return np.array([[G.ulp_error(float(g), w) for g, w in zip(row, c.values)]
                     for row, c in zip(got, cases)])


def _stats(f: Func, evaluate, cases: list[G.Case]) -> dict:
    x = np.array([c.inputs for c in cases], dtype=np.float64)
    got = evaluate(f, x)
    ulps = _ulps(got, cases).max(axis=1)
    want = np.array([[float(v) for v in c.values] for c in cases])
    rel = G.relative_error(got, want).max(axis=1)
    i = int(np.argmax(ulps))
    return dict(max=float(ulps.max()), p99=float(np.percentile(ulps, 99)), rel=float(rel.max()),
                worst=cases[i], n=len(cases), got=got)


def _fmt_ulps(v: float) -> str:
    if math.isinf(v):
        return "inf"
    if v < 10:
        return f"{v:.2f}"
    return f"{v:.3g}"


def _before_module(mod: Module) -> types.ModuleType | None:
    funcs = []
    for f in mod.funcs:
        rw = REWRITTEN.get((mod.name, f.name))
        if rw is not None:
            funcs.append(Func(f.name, f.args, f.kind, rw.before, f.summary, f.equations))
    if not funcs:
        return None
    m = Module(mod.name, mod.generator, mod.title, mod.doc, mod.inputs, tuple(funcs))
    return load_module(render_python(m), f"before.{mod.name}")


def measure(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden]) -> list[dict]:
    """One row per function: stats over the golden vectors and over vectors + sample."""
    rows = []
    for m in mods:
        gold = golds[m.name]
        module = load_module(code[m.name], f"measure.{m.name}")
        evaluate = numpy_evaluator(module)
        before = _before_module(m)
        by = gold.by_func()
        for f in m.funcs:
            vec = by.get(f.name, [])
            allc = vec + _sample_cases(m, f)
            row = dict(topic=m.name, func=f.name, vec=_stats(f, evaluate, vec),
                       all=_stats(f, evaluate, allc))
            want, scale = G.want_arrays(vec)
            row["scaled"] = float(G.scaled_error(row["vec"]["got"], want, scale).max())
            if before is not None and (m.name, f.name) in REWRITTEN:
                row["before"] = _stats(f, numpy_evaluator(before), allc)
                row["before_vec"] = _stats(f, numpy_evaluator(before), vec)
                row["why"] = REWRITTEN[(m.name, f.name)].why
            rows.append(row)
    return rows


def _case_text(c: G.Case, f_args: tuple[str, ...]) -> str:
    return f"{c.label} ({', '.join(f'{a}={x!r}' for a, x in zip(f_args, c.inputs))})"


def render(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden]) -> str:
    """Text of derive/ACCURACY.md (measures, so takes seconds).

    ``code``: topic -> numpy module text; ``golds``: topic -> golden vectors.
    """
    rows = measure(mods, code, golds)
    args = {(m.name, f.name): tuple(a.name for a in f.args) for m in mods for f in m.funcs}
    fp = fingerprint(mods, code, golds)
    out = [
        "# Accuracy of the generated code",
        "",
        "Generated by `python -m derive --write` (derive/golden_accuracy.py) -- do not edit.",
        "`python -m derive --check` reports it stale when the generated numpy code, the golden",
        "vectors or the measurement change (fingerprint below); only `--write` remeasures.",
        "",
        f"{_FP_LINE}{fp} -->",
        "",
        "Errors of the generated **numpy** functions against the high-precision values of the",
        "symbolic expressions (mpmath, >= 45 digits, derive/golden.py), in ULPs of the exact",
        "value: `|got - want| / ulp(want)` (a correctly rounded result is <= 0.5 ULP).  The scalar",
        "kernels, their numba compilation and the C99 code evaluate the same operations and are",
        "checked against the same vectors (tests/test_golden.py, `python -m derive --check`).",
        "",
        f"* *vectors*: the committed golden vectors (dualopt/_generated/golden/, {G.N_RANDOM} seeded",
        "  draws per function plus the named edge cases: zeros, degenerate branches, extreme",
        "  magnitudes);",
        f"* *all*: the vectors plus {N_SAMPLE} further seeded draws per function from the declared",
        "  ranges (derive.golden.RANGES);",
        "* *max rel*: the largest relative error `|got - want| / |want|` over *all*; `inf` means a",
        "  result that should be exactly 0 (or infinite) is not;",
        "* *scaled*: the largest error over the vectors relative to the condition scale",
        "  `|f| + sum_i |x_i df/dx_i|`, which `--check` bounds by 1e-11.",
        "",
        "| function | vectors max | vectors p99 | all max | all p99 | max rel | scaled |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        v, a = r["vec"], r["all"]
        out.append(f"| {r['topic']}.{r['func']} | {_fmt_ulps(v['max'])} | {_fmt_ulps(v['p99'])} | "
                   f"{_fmt_ulps(a['max'])} | {_fmt_ulps(a['p99'])} | {a['rel']:.2g} | "
                   f"{r['scaled']:.2g} |")
    lossy = [r for r in rows if r["all"]["rel"] > LOSS]
    out += ["", f"## Functions losing more than {LOSS:g} relative", ""]
    if not lossy:
        out.append("None.")
    else:
        out += [
            "Where the scaled error stays at rounding level, the loss is the problem's own",
            "conditioning at that input (a small result of large, nearly cancelling exact",
            "terms: any evaluation in double precision of rounded intermediate quantities",
            "loses it), not the formula's; the case is a degenerate one the vectors name.",
            "",
            "| function | max rel | worst case | scaled | cause |",
            "| --- | ---: | --- | ---: | --- |",
        ]
        for r in lossy:
            cause = ("conditioning of the problem" if r["scaled"] <= 1e-13
                     else "formula (rounding far above the condition scale)")
            out.append(f"| {r['topic']}.{r['func']} | {r['all']['rel']:.2g} | "
                       f"{_case_text(r['all']['worst'], args[(r['topic'], r['func'])])} | "
                       f"{r['scaled']:.2g} | {cause} |")
    out += ["", "## Better-conditioned forms (before / after)", ""]
    rw = [r for r in rows if "before" in r]
    if not rw:
        out.append("None.")
    else:
        out += [
            "The form the derivation produces first (*before*) and the form emitted (*after*,",
            "derive/golden_conditioning.py; an identity checked by sympy), measured on the same",
            "points.",
            "",
            "| function | why | before: all max ULP | before: max rel | before: worst case | "
            "after: all max ULP | after: max rel |",
            "| --- | --- | ---: | ---: | --- | ---: | ---: |",
        ]
        for r in rw:
            b, a = r["before"], r["all"]
            out.append(f"| {r['topic']}.{r['func']} | {r['why']} | {_fmt_ulps(b['max'])} | "
                       f"{b['rel']:.2g} | {_case_text(b['worst'], args[(r['topic'], r['func'])])} | "
                       f"{_fmt_ulps(a['max'])} | {a['rel']:.2g} |")
    out.append("")
    return "\n".join(out)
