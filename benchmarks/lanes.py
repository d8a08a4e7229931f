"""Two lanes from one definition: the engine's own decision chain on two problems in lock-step (an experiment).

The compiled engine decides one run's u at a time, and a decision is a chain of dependent divisions and
square roots (the bracket, V' at each iterate, the interpolation), so a core mostly waits on it;
``anchor.run(..., lanes=2)`` shows that two runs interleaved by hand run 1.6x faster per run-step.
This module asks whether the same holds for the engine's *own* decision code, without a second copy
of it: :func:`lane_source` rewrites an elementwise function of :mod:`dualopt.solver` /
:mod:`dualopt.decision` / :mod:`dualopt.laws` (the definitions both engines run) into a function of two
problems, by its syntax tree:

* every local name ``x`` becomes ``x_0`` and ``x_1`` (one per lane), every statement is written once per
  lane, and the parameters are those of lane 0, then those of lane 1, then the options of :data:`UNIFORM`
  (the same for every run of a batch) once;
* ``anyof(m)`` -- the only place where the elements of a batch meet -- becomes ``m_0 or m_1``, and so
  does the test of an ``if`` (its tests are uniform over a batch or an ``anyof``), so a loop runs until
  both lanes are done and each lane's own ``where(active, ...)`` leaves it unchanged after its end: the
  numpy engine's batch semantics on a batch of two;
* a call of another rewritten function ``g`` (a data-dependent loop inside) becomes one call of its lane
  form; every other call (the generated kernels, the primitives' scalar forms, the global minimiser) is
  made once per lane.

:func:`lane_functions` compiles the results with the engine's own compiled callees
(:func:`dualopt.compiled.scalar_functions`), and :func:`compare` times them against the engine's one-lane
compiled function on the same problems; the two must agree bit for bit (the elementwise definitions give
each element a result independent of the others).
``python benchmarks/lanes.py`` prints the comparison.
"""

from __future__ import annotations

import ast
import copy
import inspect
import itertools
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

try:
    from dualopt import compiled
except ImportError:  # pragma: no cover - run as a script outside the package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dualopt import compiled

from dualopt import decision, laws, solver

#: the decision chain of dual projection: the functions with a loop or a branch that depends on the data
LANE_FUNCTIONS = {"dual_projection_law": laws, "decide_core": decision, "solve_core": solver,
                  "chandrupatla_core": solver, "bisect_core": solver, "newton_core": solver}
LANES = 2
#: parameters that are the same for every run of a batch (the solver's options, the law's code): passed once, not
#: per lane (CPython passes a call of more than 30 arguments as one tuple, which numba cannot inline)
UNIFORM = frozenset({"method", "which", "xtol", "rtol", "maxiter", "has_umax", "u_max", "policy_global",
                     "verify_global", "roundoff_tol", "have_global"})


def _per_lane_names(fdef: ast.FunctionDef) -> set:
    """The names of a function that get one copy per lane: its parameters and every name it assigns, less the
    targets of its ``for`` loops (uniform over the lanes: a trip count never depends on one lane) and the
    :data:`UNIFORM` options."""
    loops = {n.id for f in ast.walk(fdef) if isinstance(f, ast.For) for n in ast.walk(f.target)
             if isinstance(n, ast.Name)}
    names = {a.arg for a in fdef.args.args}
    stored = {n.id for n in ast.walk(fdef) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
    if stored & UNIFORM:
        raise ValueError(f"{fdef.name} assigns {sorted(stored & UNIFORM)}, which lane_form passes once")
    return (names | stored) - loops - UNIFORM


class _Lane(ast.NodeTransformer):
    """An expression of one lane: per-lane names suffixed, ``anyof(m)`` made the ``or`` of the lanes."""

    def __init__(self, names: set, lane: int):
        self.names, self.lane = names, lane

    def visit_Name(self, node):
        if node.id in self.names:
            return ast.copy_location(ast.Name(f"{node.id}_{self.lane}", node.ctx), node)
        return node

    def visit_Call(self, node):
        if isinstance(node.func, ast.Name) and node.func.id == "anyof":
            if len(node.args) != 1:
                raise ValueError("anyof takes one argument")
            return _across(node.args[0], self.names)
        if isinstance(node.func, ast.Name) and node.func.id in LANE_FUNCTIONS:
            raise ValueError(f"{node.func.id}(...) inside an expression: call it in an assignment of its own")
        return self.generic_visit(node)


def _lane(node, names: set, lane: int):
    return _Lane(names, lane).visit(copy.deepcopy(node))


def _across(node, names: set):
    """``node`` of lane 0 ``or`` ... ``or`` the last lane (a batch-wide test)."""
    return ast.BoolOp(ast.Or(), [_lane(node, names, k) for k in range(LANES)])


class _Rewrite:
    """The statements of one function, once per lane (see the module docstring)."""

    def __init__(self, names: set):
        self.names = names
        self.tmp = itertools.count()

    def block(self, body: list) -> list:
        out = []
        for st in body:
            out += self.statement(st)
        return out

    def statement(self, st) -> list:
        if isinstance(st, ast.Expr) and isinstance(st.value, ast.Constant):
            return []  # a docstring
        if isinstance(st, ast.Assign) and len(st.targets) == 1:
            call = st.value
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id in LANE_FUNCTIONS:
                n = next(self.tmp)
                tmps = [f"_lane_out{n}_{k}" for k in range(LANES)]
                params = _params(call.func.id)
                if len(params) != len(call.args) or call.keywords:
                    raise ValueError(f"{call.func.id}(...): positional arguments only, all of them")
                args = [_lane(a, self.names, k) for k in range(LANES) for p, a in zip(params, call.args)
                        if p not in UNIFORM]
                args += [_lane(a, self.names, 0) for p, a in zip(params, call.args) if p in UNIFORM]
                out = [ast.Assign([ast.Tuple([ast.Name(t, ast.Store()) for t in tmps], ast.Store())],
                                  ast.Call(ast.Name(call.func.id + "__lanes", ast.Load()), args, []))]
                return out + [ast.Assign([_lane(st.targets[0], self.names, k)], ast.Name(tmps[k], ast.Load()))
                              for k in range(LANES)]
            return [ast.Assign([_lane(st.targets[0], self.names, k)], _lane(st.value, self.names, k))
                    for k in range(LANES)]
        if isinstance(st, ast.AugAssign):
            return [ast.AugAssign(_lane(st.target, self.names, k), st.op, _lane(st.value, self.names, k))
                    for k in range(LANES)]
        if isinstance(st, ast.If):
            return [ast.If(_across(st.test, self.names), self.block(st.body), self.block(st.orelse))]
        if isinstance(st, ast.For):
            if st.orelse:
                raise ValueError("for ... else is not rewritten")
            return [ast.For(st.target, _lane(st.iter, self.names, 0), self.block(st.body), [])]
        if isinstance(st, ast.Return):
            return [ast.Return(ast.Tuple([_lane(st.value, self.names, k) for k in range(LANES)], ast.Load()))]
        if isinstance(st, (ast.Break, ast.Continue, ast.Pass)):
            return [st]
        raise ValueError(f"line {st.lineno}: {type(st).__name__} is not rewritten")


def _params(name: str) -> list:
    return list(inspect.signature(getattr(LANE_FUNCTIONS[name], name)).parameters)


def lane_source(fn) -> str:
    """The source of ``fn``'s lane form, ``<name>__lanes(<lane 0's parameters>, <lane 1's parameters>)``,
    which returns ``(lane 0's result, lane 1's result)``; a parameter of :data:`UNIFORM` is passed once, after the
    lanes' own."""
    fdef = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    names = _per_lane_names(fdef)
    params = [a.arg for a in fdef.args.args]
    new = ast.FunctionDef(name=fdef.name + "__lanes",
                          args=ast.arguments(posonlyargs=[], args=[ast.arg(f"{p}_{k}") for k in range(LANES)
                                                                   for p in params if p not in UNIFORM]
                                             + [ast.arg(p) for p in params if p in UNIFORM],
                                             kwonlyargs=[], kw_defaults=[], defaults=[]),
                          body=_Rewrite(names).block(fdef.body), decorator_list=[], returns=None, type_params=[])
    return ast.unparse(ast.fix_missing_locations(ast.Module([new], type_ignores=[])))


def lane_functions() -> dict:
    """``name -> compiled lane form`` of :data:`LANE_FUNCTIONS`, over the engine's compiled callees."""
    from dualopt.elementwise import compile_scalar

    callees = compiled.scalar_functions()
    funcs = {}
    for name, module in LANE_FUNCTIONS.items():
        ns = dict(module.__dict__)
        ns.update(callees)
        exec(compile(lane_source(getattr(module, name)), f"<lane form of {name}>", "exec"), ns)
        funcs[name + "__lanes"] = ns[name + "__lanes"]
    import numba

    # the engine's options, without its disk cache (the lane forms have no source file to key it by)
    jit = numba.njit(error_model="numpy", nogil=True)
    inline = numba.njit(error_model="numpy", nogil=True, inline="always")
    return compile_scalar(funcs, jit, jit_inline=inline, inline=tuple(funcs))


def compare(K: int = 200_000, repeat: int = 7, seed: int = 0, log=print) -> dict:
    """The engine's compiled ``dual_projection_law`` on K random (3.14) problems, one at a time and two at a time
    (the lane form); outputs compared bit for bit, medians of ``repeat`` interleaved calls."""
    import numba

    one = compiled.scalar_functions()["dual_projection_law"]
    two = lane_functions()["dual_projection_law__lanes"]
    eps = 4 * np.finfo(float).eps

    @numba.njit
    def run_one(b1, fe, M, lam, out):
        for i in range(b1.shape[0]):
            out[i] = one(b1[i], fe[i], 0.1, lam[i], M[i], 0, 1e-12, eps, 200, False, 0.0, False, False, 1e-9)[0]

    @numba.njit
    def run_two(b1, fe, M, lam, out):
        for i in range(0, b1.shape[0] - 1, 2):
            r0, r1 = two(b1[i], fe[i], 0.1, lam[i], M[i], b1[i + 1], fe[i + 1], 0.1, lam[i + 1], M[i + 1],
                         0, 1e-12, eps, 200, False, 0.0, False, False, 1e-9)
            out[i], out[i + 1] = r0[0], r1[0]

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import anchor

    anchor.compiled_loop()
    a_one, a_two = anchor.jitted("_solve"), anchor.jitted("_solve2")

    @numba.njit
    def anchor_one(b1, fe, M, lam, out):
        for i in range(b1.shape[0]):
            out[i] = a_one(b1[i], fe[i], 0.1, lam[i], M[i])

    @numba.njit
    def anchor_two(b1, fe, M, lam, out):
        for i in range(0, b1.shape[0] - 1, 2):
            out[i], out[i + 1] = a_two(b1[i], fe[i], M[i], b1[i + 1], fe[i + 1], M[i + 1], 0.1, lam[i])

    rng = np.random.default_rng(seed)
    K -= K % 2
    b1, fe, M = rng.uniform(0.3, 2, K), rng.uniform(-3, 3, K), 1 + rng.uniform(0, 10, K)
    lam = np.where(rng.random(K) < 0.05, 0.0, 1.0)  # a few lam = 0 (rule 2: no solve) beside their partners
    out = {k: np.empty(K) for k in ("one", "two", "anchor_one", "anchor_two")}
    fns = {"one": run_one, "two": run_two, "anchor_one": anchor_one, "anchor_two": anchor_two}
    t0 = time.perf_counter()
    for k in ("one", "two"):
        fns[k](b1, fe, M, lam, out[k])
    compile_s = time.perf_counter() - t0
    lam1 = np.ones(K)  # the anchor's solve has no lam = 0 rule: its problems all have lam = 1
    for k in ("anchor_one", "anchor_two"):
        fns[k](b1, fe, M, lam1, out[k])
    same = bool(np.array_equal(out["one"], out["two"]))
    same_anchor = bool(np.array_equal(out["anchor_one"], out["anchor_two"]))
    times: dict = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn(b1, fe, M, lam1 if k.startswith("anchor") else lam, out[k])
            times[k].append(time.perf_counter() - t)
    ns = {k: float(np.median(v) / K * 1e9) for k, v in times.items()}
    log(f"dual_projection_law, compiled, {K} problems: one at a time {ns['one']:.1f} ns, two in lock-step (lane "
        f"form) {ns['two']:.1f} ns per problem: {ns['one'] / ns['two']:.2f}x; identical: {same}; compile "
        f"{compile_s:.1f} s")
    log(f"the anchor's hand-written solve on the same problems (lam = 1): {ns['anchor_one']:.1f} ns, two in "
        f"lock-step {ns['anchor_two']:.1f} ns: {ns['anchor_one'] / ns['anchor_two']:.2f}x; identical: {same_anchor}")
    return {"problems": K, "ns": ns, "speedup": ns["one"] / ns["two"], "identical": same,
            "anchor_speedup": ns["anchor_one"] / ns["anchor_two"], "anchor_identical": same_anchor,
            "compile_s": compile_s, "repeat": repeat}


if __name__ == "__main__":  # pragma: no cover
    compare()
