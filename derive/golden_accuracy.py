"""Measured floating-point accuracy of every generated target -> derive/ACCURACY.md.

Per target (numpy modules, scalar kernels, the kernels compiled with numba, the C99 code)
and function: the max and the 99th percentile of the error in ULPs (``|got - want| /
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
from .golden_check import c_evaluations, load_module, numba_lookup, numpy_evaluator, scalar_evaluator
from .golden_conditioning import REWRITTEN

__all__ = ["N_SAMPLE", "LOSS", "OTHER_TARGETS", "render", "stale_reason", "fingerprint", "measure"]

#: Random points per function on top of the golden vectors.
N_SAMPLE = 400
SAMPLE_SEED = 2020
#: Relative error above which a function is listed (the issue's 1e-10).
LOSS = 1e-10
DOC = "derive/ACCURACY.md"
_FP_LINE = "<!-- derivation fingerprint: "


def fingerprint(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden],
                targets: dict[str, str] | None = None) -> str:
    """sha256 of what the table depends on: the numpy code of ``mods``, the code of the other
    targets (``targets``: name -> text, e.g. the kernels and the C source), their golden
    vectors (version lines dropped), the sample size and seeds, and this module's source
    (so a change of the measurement or of the layout remeasures)."""
    h = hashlib.sha256(f"{N_SAMPLE} {SAMPLE_SEED} {LOSS}\n".encode())
    h.update(Path(__file__).read_bytes())
    texts = [t for m in mods for t in (code[m.name], G.render(golds[m.name]) if m.name in golds else "missing")]
    texts += [targets[k] for k in sorted(targets or {})]
    for text in texts:
        h.update("\n".join(ln for ln in text.splitlines() if not G.VERSION_LINE.match(ln)).encode() + b"\n")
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


def _stats(f: Func, evaluate, cases: list[G.Case], got: np.ndarray | None = None) -> dict:
    """ULP and relative errors of ``got`` (default: ``evaluate(f, inputs)``) at ``cases``."""
    if got is None:
        got = evaluate(f, np.array([c.inputs for c in cases], dtype=np.float64))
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


#: Targets measured besides numpy, in the order they are reported (derive.golden_check.TARGETS).
OTHER_TARGETS = ("kernels", "numba", "c99")


def _other_targets(kmods: list[Module], targets: dict[str, str],
                   cases: dict[tuple[str, str], list[G.Case]]) -> tuple[dict, dict[str, str]]:
    """Outputs of the kernels, numba and C99 targets at ``cases``: ``({target: {(topic, func):
    outputs}}, {target: why it was not measured})``.  ``targets``: ``"kernels"`` -> kernels.py,
    ``"c99"`` / ``"c99.h"`` -> the C source and header."""
    import importlib.util

    got: dict[str, dict] = {}
    skipped: dict[str, str] = {}
    lookups = {"kernels": None, "numba": None}
    if "kernels" in targets:
        kern = load_module(targets["kernels"], "measure.kernels")
        lookups["kernels"] = lambda n: getattr(kern, n)
        if importlib.util.find_spec("numba") is not None:
            lookups["numba"] = numba_lookup(targets["kernels"])
        else:
            skipped["numba"] = "numba is not installed where the table was written"
    else:
        skipped["kernels"] = skipped["numba"] = "no kernels given"
    for t, lookup in lookups.items():
        if lookup is None:
            continue
        got[t] = {}
        for m in kmods:
            ev = scalar_evaluator(m, lookup)
            for f in m.funcs:
                x = np.array([c.inputs for c in cases[(m.name, f.name)]], dtype=np.float64)
                got[t][(m.name, f.name)] = ev(f, x)
    if "c99" in targets:
        req = [(m.name, f.name, np.array([c.inputs for c in cases[(m.name, f.name)]], dtype=np.float64))
               for m in kmods for f in m.funcs]
        from .build import C_STEM

        c = c_evaluations(targets["c99"], targets["c99.h"], C_STEM, kmods, req)
        if c is None:
            skipped["c99"] = "no C compiler where the table was written"
        else:
            got["c99"] = c
    else:
        skipped["c99"] = "no C code given"
    return got, skipped


def measure(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden],
            targets: dict[str, str] | None = None, kmods: list[Module] | None = None
            ) -> tuple[list[dict], dict[str, str]]:
    """One row per function: numpy stats over the golden vectors and over vectors + sample,
    and (``row["targets"][name]``) the same for the kernels, numba and C99 targets of the
    functions of ``kmods`` (the topics with kernels and C code).  Returns ``(rows, skipped)``,
    ``skipped``: target -> why it was not measured."""
    rows = []
    cases = {}
    for m in mods:
        by = golds[m.name].by_func()
        for f in m.funcs:
            vec = by.get(f.name, [])
            cases[(m.name, f.name)] = vec + _sample_cases(m, f)
    kmods = kmods or []
    other, skipped = _other_targets(kmods, targets or {}, cases)
    for m in mods:
        gold = golds[m.name]
        module = load_module(code[m.name], f"measure.{m.name}")
        evaluate = numpy_evaluator(module)
        before = _before_module(m)
        by = gold.by_func()
        for f in m.funcs:
            vec = by.get(f.name, [])
            allc = cases[(m.name, f.name)]
            row = dict(topic=m.name, func=f.name, vec=_stats(f, evaluate, vec),
                       all=_stats(f, evaluate, allc), targets={})
            want, scale = G.want_arrays(vec)
            row["scaled"] = float(G.scaled_error(row["vec"]["got"], want, scale).max())
            for t in OTHER_TARGETS:
                got = other.get(t, {}).get((m.name, f.name))
                if got is not None:
                    row["targets"][t] = dict(vec=_stats(f, None, vec, got[:len(vec)]),
                                             all=_stats(f, None, allc, got),
                                             same=bool(np.array_equal(got, row["all"]["got"], equal_nan=True)))
            if before is not None and (m.name, f.name) in REWRITTEN:
                row["before"] = _stats(f, numpy_evaluator(before), allc)
                row["before_vec"] = _stats(f, numpy_evaluator(before), vec)
                row["why"] = REWRITTEN[(m.name, f.name)].why
            rows.append(row)
    return rows, skipped


def _case_text(c: G.Case, f_args: tuple[str, ...]) -> str:
    return f"{c.label} ({', '.join(f'{a}={x!r}' for a, x in zip(f_args, c.inputs))})"


def render(mods: list[Module], code: dict[str, str], golds: dict[str, G.Golden],
           targets: dict[str, str] | None = None, kmods: list[Module] | None = None) -> str:
    """Text of derive/ACCURACY.md (measures, so takes seconds; numba compiles every kernel).

    ``code``: topic -> numpy module text; ``golds``: topic -> golden vectors; ``targets``:
    the other targets' code (``"kernels"``, ``"c99"``, ``"c99.h"``) for the topics ``kmods``.
    """
    rows, skipped = measure(mods, code, golds, targets, kmods)
    args = {(m.name, f.name): tuple(a.name for a in f.args) for m in mods for f in m.funcs}
    fp = fingerprint(mods, code, golds, targets)
    out = [
        "# Accuracy of the generated code",
        "",
        "Generated by `python -m derive --write` (derive/golden_accuracy.py) -- do not edit.",
        "`python -m derive --check` reports it stale when the generated numpy code, the golden",
        "vectors or the measurement change (fingerprint below); only `--write` remeasures.",
        "",
        f"{_FP_LINE}{fp} -->",
        "",
        "Errors of the generated code against the high-precision values of the symbolic",
        "expressions (mpmath, >= 45 digits, derive/golden.py), in ULPs of the exact value:",
        "`|got - want| / ulp(want)` (a correctly rounded result is <= 0.5 ULP).  The first table",
        "is the **numpy** modules; the next ones are the other targets on the same points: the",
        "scalar **kernels** (plain CPython), the same kernels compiled with **numba** as the",
        "compiled engine compiles them, and the **C99** library (gcc, `-std=c99 -O2`, no",
        "`-ffast-math`).",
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
    for t in OTHER_TARGETS:
        out += ["", f"### Target {t}", ""]
        if t in skipped:
            out.append(f"Not measured: {skipped[t]}.")
            continue
        trows = [r for r in rows if t in r["targets"]]
        same = sum(r["targets"][t]["same"] for r in trows)
        out += [f"{same} of {len(trows)} functions give the numpy module's bits at every point.", "",
                "| function | vectors max | vectors p99 | all max | all p99 | max rel | same bits as numpy |",
                "| --- | ---: | ---: | ---: | ---: | ---: | :---: |"]
        for r in trows:
            v, a = r["targets"][t]["vec"], r["targets"][t]["all"]
            out.append(f"| {r['topic']}.{r['func']} | {_fmt_ulps(v['max'])} | {_fmt_ulps(v['p99'])} | "
                       f"{_fmt_ulps(a['max'])} | {_fmt_ulps(a['p99'])} | {a['rel']:.2g} | "
                       f"{'yes' if r['targets'][t]['same'] else 'no'} |")
    lossy = [(t, r, st) for r in rows for t, st in [("numpy", r)] + [(k, v) for k, v in r["targets"].items()]
             if st["all"]["rel"] > LOSS]
    out += ["", f"## Functions losing more than {LOSS:g} relative", ""]
    if not lossy:
        out.append("None, on any target.")
    else:
        out += [
            "Where the scaled error stays at rounding level, the loss is the problem's own",
            "conditioning at that input (a small result of large, nearly cancelling exact",
            "terms: any evaluation in double precision of rounded intermediate quantities",
            "loses it), not the formula's; the case is a degenerate one the vectors name.",
            "",
            "| target | function | max rel | worst case | scaled | cause |",
            "| --- | --- | ---: | --- | ---: | --- |",
        ]
        for t, r, st in lossy:
            cause = ("conditioning of the problem" if r["scaled"] <= 1e-13
                     else "formula (rounding far above the condition scale)")
            out.append(f"| {t} | {r['topic']}.{r['func']} | {st['all']['rel']:.2g} | "
                       f"{_case_text(st['all']['worst'], args[(r['topic'], r['func'])])} | "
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
