"""Golden vectors: what every generated function must return, computed in high precision.

For every function of every topic (:func:`derive.topics.derive_all` and the numpy-only
:data:`derive.topics.PYTHON_ONLY`), :func:`cases` picks a seeded sample of inputs drawn
from each symbol's declared range (:data:`RANGES`) plus labelled edge cases
(:data:`COMMON_EDGES` and the topic's own :data:`TOPIC_EDGES`: zeros, degenerate
branches, extreme magnitudes).  :func:`compute` evaluates the *symbolic* expressions
(``sympy.lambdify`` to mpmath, no common subexpressions, none of the generated code) at
those inputs, read as exact binary doubles, at two working precisions and keeps a value
only when both agree to :data:`AGREE_DIGITS` digits; it is stored rounded to
:data:`DIGITS` significant digits.

Next to each value the file stores its *condition scale*
``|f| + sum_i |x_i df/dx_i|`` (3 digits, from a high-precision central difference).  A
target's error is measured relative to that scale (:func:`scaled_error`): a formula
evaluated stably in double precision stays within a small multiple of the unit
roundoff of it however ill-conditioned the problem is at that point (e.g.
``sqrt(lam/alpha) - M`` near the learning threshold), while a changed formula misses by
O(1).  Exact values (zeros where ``f`` is locally constant, infinities of the
``alpha = 0`` limits) must be reproduced exactly.

The vectors are written by ``python -m derive --write`` to
``dualopt/_generated/golden/<topic>.csv`` (:data:`GOLDEN_DIR`), one small text file per
topic with a header naming the generator, the sympy and mpmath versions and the input
hashes.  High precision is only evaluated when a file is missing or stale (its hashes or
inputs no longer match the derivation): ``--write`` otherwise keeps the committed values,
and ``--check`` never evaluates anything in high precision (:func:`stale_reason`).
"""

from __future__ import annotations

import hashlib
import math
import re
import zlib
from dataclasses import dataclass, field

import mpmath
import numpy as np
import sympy

from .codegen import Func, Module, input_hash

__all__ = [
    "GOLDEN_DIR", "DIGITS", "RANGES", "COMMON_EDGES", "TOPIC_EDGES", "Case", "Golden",
    "draw_inputs", "cases", "output_names", "expressions_hash", "compute", "render",
    "parse", "stale_reason", "scaled_error", "hp_values", "VERSION_LINE",
]

#: Package folder of the golden files, relative to the repository root.
GOLDEN_DIR = "dualopt/_generated/golden"
GENERATOR = "derive.golden.compute"
#: Significant digits stored per value.
DIGITS = 40
#: The two working precisions (decimal digits) and the digits they must agree to.
PRECISIONS = (60, 100)
AGREE_DIGITS = 45
#: Further precisions tried when the first two disagree (cancellation deeper than ~15 digits).
ESCALATE = ((150, 250), (300, 500))
#: Random points per function in the committed vectors (the edge cases come on top).
N_RANDOM = 8
SEED = 20
#: Relative step of the central difference behind the condition scale: the size of a
#: perturbation a few thousand rounding errors make, so that at a point where ``f`` is not
#: differentiable (``sqrt`` at the learning threshold) the scale is the change such a
#: perturbation causes, not an infinite derivative.
FD_STEP = mpmath.mpf("1e-12")

#: A header line that records a tool version; never a reason for ``--check`` to fail.
VERSION_LINE = re.compile(r"^(#|//) (sympy|mpmath) [0-9][^ ]*$")

# Ranges where every generated function is defined (b1 != 0, P_bb > 0, M > 1, ...).
RANGES: dict[str, tuple[float, float]] = {
    "u": (-4.0, 4.0),
    "b1": (0.1, 3.0),  # sign drawn separately (SIGNED)
    "free_err": (-4.0, 4.0),
    "alpha": (0.01, 2.0),
    "lam": (0.0, 3.0),
    "M": (1.05, 8.0),
    "P_bb": (0.1, 4.0),
    "Pbc_z": (-1.0, 1.0),  # scaled by 0.99 sqrt(P_bb zPccz): P > 0 (draw_inputs)
    "zPccz": (0.0, 4.0),
    "s1": (0.1, 3.0),
    "s0": (-4.0, 4.0),
    "Cz_p": (-4.0, 4.0),
    "Cz_m": (-4.0, 4.0),
    "y_ref": (-2.0, 2.0),
    "b1_p": (0.1, 3.0),
    "b1_m": (0.1, 3.0),
    # two-step horizon (derive/horizon.py): planned inputs, further estimates, known parts
    "u1": (-4.0, 4.0),
    "u2": (-4.0, 4.0),
    "b2": (-3.0, 3.0),
    "a1": (-3.0, 3.0),
    "Cz": (-4.0, 4.0),
    "y_ref1": (-2.0, 2.0),
    "y_ref2": (-2.0, 2.0),
    "w2": (-4.0, 4.0),
    "S2": (0.0, 8.0),  # a sum of squares
    # N-step horizon stage functions (derive/horizon.py): stage scalars and Gram entries
    "y_hat": (-4.0, 4.0),
    "hPh": (0.0, 8.0),  # h'h or h'Ph >= 0
    "g_ab": (-4.0, 4.0),
    "g_ah": (-4.0, 4.0),
    "g_bh": (-4.0, 4.0),
}
#: Symbols drawn with a random sign (the magnitude from RANGES).
SIGNED = frozenset({"b1", "b1_p", "b1_m"})
#: Functions whose costs assume 0 <= lam <= 1 ((3.4), (5.9)): lam drawn from a third of its range.
LAM_UNIT = ("plant_model", "padilla")


def draw_inputs(rng: np.random.Generator, names, n: int, *, func: str = "") -> dict[str, np.ndarray]:
    """``n`` points of the symbols ``names`` from :data:`RANGES`, one array per name.

    ``Pbc_z`` is scaled so that ``Pbc_z**2 <= P_bb zPccz`` (P > 0, Cauchy-Schwarz in the
    P metric); for the functions in :data:`LAM_UNIT` (by name prefix), ``lam`` is in [0, 1].
    """
    out = {}
    for nm in names:
        lo, hi = RANGES[nm]
        x = rng.uniform(lo, hi, n)
        if nm in SIGNED:
            x = x * rng.choice([-1.0, 1.0], n)
        out[nm] = x
    if "Pbc_z" in out:
        P = out.get("P_bb", rng.uniform(*RANGES["P_bb"], n))
        c = out.get("zPccz", rng.uniform(*RANGES["zPccz"], n))
        out["Pbc_z"] = out["Pbc_z"] * 0.99 * np.sqrt(P * c)
    if func.startswith(LAM_UNIT) and "lam" in out:
        out["lam"] = out["lam"] / 3.0
    return out


#: A typical interior point; every edge case changes a few of its coordinates.
BASE = {
    "u": 0.7, "b1": 1.3, "free_err": 0.9, "alpha": 0.2, "lam": 1.5, "M": 2.5,
    "P_bb": 0.8, "Pbc_z": 0.3, "zPccz": 1.1, "s1": 1.2, "s0": -0.6, "Cz_p": 0.4,
    "Cz_m": -0.3, "y_ref": 0.5, "b1_p": 1.1, "b1_m": 0.9, "u1": 0.6, "u2": -0.4,
    "b2": 0.5, "a1": -0.7, "Cz": 0.8, "y_ref1": 0.5, "y_ref2": -0.2, "w2": 0.3, "S2": 1.7,
    "y_hat": 0.6, "hPh": 2.2, "g_ab": 0.4, "g_ah": -0.3, "g_bh": 0.7,
}
#: Edge cases every topic gets (only the overrides naming a function's arguments apply).
COMMON_EDGES: tuple[tuple[str, dict[str, float]], ...] = (
    ("base", {}),
    ("zero-u", {"u": 0.0}),
    ("zero-free_err", {"free_err": 0.0}),
    ("zero-lam", {"lam": 0.0}),
    ("zero-alpha", {"alpha": 0.0}),
    ("zero-alpha-lam", {"alpha": 0.0, "lam": 0.0}),
    ("tiny-b1", {"b1": 1e-8}),
    ("tiny-b1-neg", {"b1": -1e-8}),
    ("tiny-lam", {"lam": 1e-12}),
    ("tiny-alpha", {"alpha": 1e-12}),
    ("tiny-free_err", {"free_err": 1e-10}),
    ("tiny-u", {"u": 1e-9}),
    ("large-u", {"u": 1e6}),
    ("large-free_err", {"free_err": 1e6}),
    ("large-lam", {"lam": 1e8}),
    ("large-M", {"M": 1e8}),
    ("huge-M", {"M": 1e15}),
)
def _near_learning_threshold(seed: int, n: int = 8) -> tuple[tuple[str, dict[str, float]], ...]:
    """``n`` seeded points just above the learning threshold ``lam = alpha M**2 (1 + d)``.

    ``alpha``, ``M`` and the relative distance ``d`` (1e-13 to 1e-3) are drawn log-uniform,
    so ``alpha*M**2`` is not exactly representable (as it is at ``learning-just-above``):
    the learning bound's accuracy there is shown on general points, not on one lucky one.
    """
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        alpha = float(10 ** rng.uniform(-3, 1))
        M = float(1 + 10 ** rng.uniform(-2, 2))
        lam = float(alpha * M * M * (1 + 10 ** rng.uniform(-13, -3)))
        out.append((f"near-threshold-{k}", {"alpha": alpha, "M": M, "lam": lam}))
    return tuple(out)


#: The degenerate branches each topic names.
TOPIC_EDGES: dict[str, tuple[tuple[str, dict[str, float]], ...]] = {
    "dual_projection": (
        # sqrt(lam/alpha) = M: the learning bound (4.11) switches on
        ("learning-threshold", {"alpha": 1.0, "M": 2.0, "lam": 4.0}),
        ("learning-just-above", {"alpha": 1.0, "M": 2.0, "lam": 4.000001}),
        ("learning-far-above", {"alpha": 1e-3, "M": 1.5, "lam": 50.0}),
        ("zero-free_err-alpha", {"free_err": 0.0, "alpha": 0.0}),
    ) + _near_learning_threshold(411),
    "dual_ls": (
        ("zero-Pbc_z", {"Pbc_z": 0.0}),
        ("zero-zPccz", {"zPccz": 0.0, "Pbc_z": 0.0}),
        ("tiny-P_bb", {"P_bb": 1e-8, "Pbc_z": 1e-5}),
        ("large-P_bb", {"P_bb": 1e6, "Pbc_z": 10.0}),
        ("gamma-star-positive", {"alpha": 1e-3, "lam": 50.0}),
        ("zero-free_err-alpha", {"free_err": 0.0, "alpha": 0.0}),
    ),
    "dual_gain": (
        # h'h = M - 1 + u**2 -> 0: the gain cost is singular at z = 0, u = 0
        ("small-hh", {"M": 1.0 + 2.0**-20, "u": 1e-4}),
        ("M-one", {"M": 1.0}),
    ),
    "dual_taylor": (
        ("uc-zero", {"free_err": 0.0}),
        ("three-uc2-equals-M", {"b1": 1.0, "alpha": 0.0, "free_err": 1.0, "M": 3.0}),
    ),
    "dual_minmax": (
        ("vc-equals-v1", {"u": 0.0, "free_err": 1.0, "lam": 2.0, "M": 2.0}),
    ),
    "dual_pole_placement": (
        ("zero-s0", {"s0": 0.0}),
        ("tiny-s1", {"s1": 1e-8}),
        ("learning-threshold", {"alpha": 1.0, "M": 2.0, "lam": 4.0}),
        ("zero-s0-alpha", {"s0": 0.0, "alpha": 0.0}),
    ) + _near_learning_threshold(619),
    "closed_forms": (
        ("zero-Pbc_z", {"Pbc_z": 0.0}),
        ("zero-y_ref", {"y_ref": 0.0}),
        ("lam-one", {"lam": 1.0}),
        # b1**2 + alpha - lam P_bb = 2**-30 exactly: the Goodwin cost nearly flat (5.7)
        ("goodwin-near-flat", {"b1": 1.0, "alpha": 2.0**-30, "lam": 2.0, "P_bb": 0.5}),
        ("equal-b1", {"b1_p": 1.0, "b1_m": 1.0}),
        ("tiny-P_bb", {"P_bb": 1e-8, "Pbc_z": 1e-5}),
    ),
    "dual_horizon": (
        ("zero-inputs", {"u1": 0.0, "u2": 0.0}),
        ("zero-S2", {"S2": 0.0}),
        ("large-inputs", {"u1": 1e5, "u2": -1e5}),
        # N-step stage functions: empty regressor part, a large one, an uncorrelated pair
        ("zero-hPh", {"hPh": 0.0}),
        ("large-hPh", {"hPh": 1e8}),
        ("zero-g_ah", {"g_ah": 0.0}),
        ("pair-near-singular", {"g_ab": 1.0 + 2.0**-30, "g_ah": 1.0, "g_bh": 1.0, "hPh": 0.0}),
        ("zero-y_hat", {"y_hat": 0.0}),
    ),
}
#: Base-point changes for functions whose domain is narrower than BASE (by name prefix).
BASE_FOR = {LAM_UNIT: {"lam": 0.4}}


@dataclass(frozen=True)
class Case:
    """One golden input of one function and, once computed, its outputs.

    ``values`` are decimal strings with :data:`DIGITS` significant digits (``inf``,
    ``-inf`` for the exact limits); ``scales`` the condition scales (3 digits).
    """

    func: str
    label: str
    inputs: tuple[float, ...]
    values: tuple[str, ...] = ()
    scales: tuple[str, ...] = ()


@dataclass
class Golden:
    """The golden vectors of one topic (one file)."""

    topic: str
    header: dict[str, str]
    signatures: dict[str, tuple[tuple[str, ...], tuple[str, ...]]]
    cases: list[Case]
    excluded: list[tuple[Case, str]] = field(default_factory=list)

    def by_func(self) -> dict[str, list[Case]]:
        out: dict[str, list[Case]] = {f: [] for f in self.signatures}
        for c in self.cases:
            out.setdefault(c.func, []).append(c)
        return out


def output_names(f: Func) -> tuple[str, ...]:
    """Names of the outputs of ``f`` in return order (poly: ``c5 .. c0``)."""
    if f.kind == "scalar":
        return (f.returns[0][0] if f.returns else "value",)
    if f.kind == "poly":
        deg = len(f.exprs) - 1
        return tuple(f"c{deg - i}" for i in range(deg + 1))
    return tuple(n for n, _ in f.returns)


def expressions_hash(mod: Module) -> str:
    """sha256 of every function's name, arguments and srepr of its expressions."""
    h = hashlib.sha256()
    for f in mod.funcs:
        h.update(f"{f.name}({', '.join(a.name for a in f.args)})\n".encode())
        for e in f.exprs:
            h.update(sympy.srepr(sympy.sympify(e)).encode() + b"\n")
    return h.hexdigest()


def _seed(topic: str, func: str) -> list[int]:
    return [SEED, zlib.crc32(f"{topic}.{func}".encode())]


def cases(mod: Module, f: Func) -> list[Case]:
    """The inputs of ``f``: :data:`N_RANDOM` seeded draws, then the edge cases (deduplicated)."""
    names = [a.name for a in f.args]
    rng = np.random.default_rng(_seed(mod.name, f.name))
    x = draw_inputs(rng, names, N_RANDOM, func=f.name)
    out = [Case(f.name, f"random-{i}", tuple(float(x[n][i]) for n in names))
           for i in range(N_RANDOM)]
    base = {n: BASE[n] for n in names}
    for prefixes, change in BASE_FOR.items():
        if f.name.startswith(prefixes):
            base.update({k: v for k, v in change.items() if k in base})
    seen = set()
    for label, change in COMMON_EDGES + TOPIC_EDGES.get(mod.name, ()):
        if change and not set(change) & set(names):
            continue
        point = dict(base)
        point.update({k: v for k, v in change.items() if k in point})
        if f.name.startswith(LAM_UNIT) and not 0.0 <= point.get("lam", 0.0) <= 1.0:
            continue  # outside the domain of (3.4), (5.9)
        key = tuple(float(point[n]) for n in names)
        if key in seen:
            continue
        seen.add(key)
        out.append(Case(f.name, label, key))
    return out


# --------------------------------------------------------------------------- high precision


def _mp_ratio_inf(num, den):
    if den != 0:
        return num / den
    return mpmath.inf if num > 0 else mpmath.mpf(0)


def _mp_signed(a, x):
    if a == 0:
        return mpmath.mpf(0)
    return x if a > 0 else -x


def _mp_max(*xs):
    return max(xs)


def _mp_min(*xs):
    return min(xs)


def _mp_sub_sq(c, a, x):  # derive.symbols.sub_sq: its exact value
    return c - a * x**2


_MP_NAMESPACE = {"ratio_inf": _mp_ratio_inf, "signed": _mp_signed, "Max": _mp_max,
                 "Min": _mp_min, "sub_sq": _mp_sub_sq}
_LAMBDAS: dict = {}


def _mp_function(f: Func):
    key = (f.name, f.args, f.exprs)
    if key not in _LAMBDAS:
        _LAMBDAS[key] = sympy.lambdify(f.args, [sympy.sympify(e) for e in f.exprs],
                                       modules=[_MP_NAMESPACE, "mpmath"])
    return _LAMBDAS[key]


def _eval_at(fn, point, dps):
    with mpmath.workdps(dps):
        return [mpmath.mpmathify(v) for v in fn(*[mpmath.mpf(x) for x in point])]


def _agree(a, b) -> bool:
    if mpmath.isinf(a) or mpmath.isinf(b) or a == 0 or b == 0:
        return a == b
    return abs(a - b) <= mpmath.mpf(10) ** (-AGREE_DIGITS) * abs(b)


class NotReal(ValueError):
    """A case where the symbolic expression has no real (or no finite-limit) value."""


def hp_values(f: Func, point: tuple[float, ...]) -> list:
    """Outputs of ``f`` at ``point`` (exact doubles) to at least :data:`AGREE_DIGITS` digits.

    Raises :class:`NotReal` for a division by zero, a NaN or a complex value.  A value that
    never settles while shrinking with the working precision (cancellation to an exact
    zero) is returned as 0.
    """
    fn = _mp_function(f)
    last = None
    for lo, hi in (PRECISIONS,) + ESCALATE:
        try:
            a, b = _eval_at(fn, point, lo), _eval_at(fn, point, hi)
        except ZeroDivisionError as exc:
            raise NotReal("division by zero") from exc
        for v in b:
            if isinstance(v, mpmath.mpc) or mpmath.isnan(v):
                raise NotReal("not a real number")
        if all(_agree(x, y) for x, y in zip(a, b)):
            return b
        last = (lo, a, b)
    lo, a, b = last
    tiny = mpmath.mpf(10) ** (-(lo - 20))
    out = []
    for x, y in zip(a, b):
        if _agree(x, y):
            out.append(y)
        elif abs(x) <= tiny and abs(y) <= tiny:
            out.append(mpmath.mpf(0))
        else:
            raise NotReal(f"no {AGREE_DIGITS} digits at {ESCALATE[-1][1]} digits of precision")
    return out


def _scales(f: Func, point: tuple[float, ...], values) -> list:
    """``|f_k| + sum_i |x_i df_k/dx_i|``, each derivative a central difference of step ``FD_STEP x_i``."""
    fn = _mp_function(f)
    total = [abs(v) for v in values]
    with mpmath.workdps(PRECISIONS[1]):
        for i, xi in enumerate(point):
            if xi == 0:
                continue
            up = list(map(mpmath.mpf, point))
            dn = list(up)
            up[i] = up[i] * (1 + FD_STEP)
            dn[i] = dn[i] * (1 - FD_STEP)
            try:
                fu, fd = fn(*up), fn(*dn)
            except ZeroDivisionError:
                total = [mpmath.inf for _ in total]
                break
            for k, (a, b) in enumerate(zip(fu, fd)):
                a, b = mpmath.mpmathify(a), mpmath.mpmathify(b)
                if mpmath.isinf(a) or mpmath.isinf(b):
                    total[k] = mpmath.inf if not (a == b) else total[k]
                    continue
                total[k] += abs((a - b) / (2 * FD_STEP))  # = |x_i df/dx_i|
    return total


def _fmt(v, digits: int) -> str:
    if mpmath.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0:
        return "0"
    return mpmath.nstr(v, digits, strip_zeros=False, min_fixed=1, max_fixed=0)


def signatures(mod: Module) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    return {f.name: (tuple(a.name for a in f.args), output_names(f)) for f in mod.funcs}


def _header(mod: Module) -> dict[str, str]:
    return {
        "generator": GENERATOR,
        "sympy": sympy.__version__,
        "mpmath": mpmath.__version__,
        "input_hash": input_hash(mod.inputs),
        "expressions_hash": expressions_hash(mod),
    }


def skeleton(mod: Module) -> Golden:
    """The inputs and hashes of ``mod``'s golden file, without values (cheap)."""
    allc = [c for f in mod.funcs for c in cases(mod, f)]
    return Golden(mod.name, _header(mod), signatures(mod), allc)


def compute(mod: Module) -> Golden:
    """Golden vectors of ``mod``: every case evaluated in high precision (seconds)."""
    g = skeleton(mod)
    funcs = {f.name: f for f in mod.funcs}
    done, excluded = [], []
    for c in g.cases:
        f = funcs[c.func]
        try:
            vals = hp_values(f, c.inputs)
        except NotReal as exc:
            excluded.append((c, str(exc)))
            continue
        sc = _scales(f, c.inputs, vals)
        done.append(Case(c.func, c.label, c.inputs, tuple(_fmt(v, DIGITS) for v in vals),
                         tuple(_fmt(s, 3) for s in sc)))
    g.cases, g.excluded = done, excluded
    return g


# --------------------------------------------------------------------------- file format

_HEAD_KEYS = (
    ("sympy", "# sympy "),
    ("mpmath", "# mpmath "),
    ("input_hash", "# sha256 of symbolic inputs (srepr of the cost expressions): "),
    ("expressions_hash", "# sha256 of the evaluated expressions: "),
)


def _num(x: float) -> str:
    return repr(float(x))


def render(g: Golden) -> str:
    """Text of the golden file ``dualopt/_generated/golden/<topic>.csv``."""
    lines = [
        f"# Golden vectors of dualopt._generated.{g.topic} -- DO NOT EDIT.",
        f"# Generated by {g.header['generator']}; regenerate with `python -m derive --write`, "
        "`python -m derive --check` verifies.",
    ]
    lines += [prefix + g.header[key] for key, prefix in _HEAD_KEYS]
    lines += [
        f"# values: the symbolic expressions in mpmath at {PRECISIONS[0]} and {PRECISIONS[1]}"
        f" digits agreeing to {AGREE_DIGITS}, rounded to {DIGITS} significant digits",
        "# scales: |f| + sum_i |x_i df/dx_i| (3 digits); a target's error is measured "
        "relative to it",
        "# inputs: exact doubles (shortest repr), in argument order",
    ]
    for name, (args, outs) in g.signatures.items():
        lines.append(f"# function {name}({', '.join(args)}) -> {', '.join(outs)}")
    for c, why in g.excluded:
        lines.append(f"# excluded {c.func} {c.label} {' '.join(map(_num, c.inputs))} ({why})")
    lines.append("function,case,inputs,values,scales")
    for c in g.cases:
        lines.append(",".join((c.func, c.label, " ".join(map(_num, c.inputs)),
                               " ".join(c.values), " ".join(c.scales))))
    return "\n".join(lines) + "\n"


_FUNC_LINE = re.compile(r"^# function (\w+)\((.*)\) -> (.*)$")
_EXCL_LINE = re.compile(r"^# excluded (\w+) (\S+) (.*) \((.*)\)$")


def parse(text: str, topic: str) -> Golden:
    """Read a golden file written by :func:`render`; raises ``ValueError`` if malformed."""
    header: dict[str, str] = {}
    sigs: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
    out, excluded = [], []
    lines = text.splitlines()
    for ln in lines:
        if not ln.startswith("#"):
            continue
        if ln.startswith("# Generated by "):
            header["generator"] = ln[len("# Generated by "):].split(";")[0]
        for key, prefix in _HEAD_KEYS:
            if ln.startswith(prefix):
                header[key] = ln[len(prefix):]
        m = _FUNC_LINE.match(ln)
        if m:
            args = tuple(a for a in m.group(2).split(", ") if a)
            sigs[m.group(1)] = (args, tuple(m.group(3).split(", ")))
        m = _EXCL_LINE.match(ln)
        if m:
            inputs = tuple(float(v) for v in m.group(3).split())
            excluded.append((Case(m.group(1), m.group(2), inputs), m.group(4)))
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    if not body or body[0] != "function,case,inputs,values,scales":
        raise ValueError(f"golden file of {topic}: no column line")
    for i, ln in enumerate(body[1:], start=2):
        parts = ln.split(",")
        if len(parts) != 5 or parts[0] not in sigs:
            raise ValueError(f"golden file of {topic}: malformed row {i}: {ln[:60]}")
        args, outs = sigs[parts[0]]
        inputs = tuple(float(v) for v in parts[2].split())
        vals, scales = tuple(parts[3].split()), tuple(parts[4].split())
        if len(inputs) != len(args) or len(vals) != len(outs) or len(scales) != len(outs):
            raise ValueError(f"golden file of {topic}: wrong field count in row {i}")
        out.append(Case(parts[0], parts[1], inputs, vals, scales))
    for key in ("generator", "input_hash", "expressions_hash"):
        if key not in header:
            raise ValueError(f"golden file of {topic}: header line {key!r} missing")
    return Golden(topic, header, sigs, out, excluded)


def stale_reason(committed: Golden | None, fresh: Golden) -> str | None:
    """Why ``committed`` no longer belongs to the derivation ``fresh`` (a :func:`skeleton`).

    ``None`` when the expressions and inputs are unchanged; the sympy and mpmath versions
    are not compared (the values depend only on the expressions and the inputs).
    """
    if committed is None:
        return "missing"
    for key in ("input_hash", "expressions_hash"):
        if committed.header.get(key) != fresh.header[key]:
            return f"{key.replace('_', ' ')} differs"
    if committed.signatures != fresh.signatures:
        return "function signatures differ"
    have = {(c.func, c.label, c.inputs) for c in committed.cases}
    have |= {(c.func, c.label, c.inputs) for c, _ in committed.excluded}
    want = {(c.func, c.label, c.inputs) for c in fresh.cases}
    if have != want:
        return f"inputs differ ({len(have ^ want)} case(s))"
    return None


# --------------------------------------------------------------------------- errors


def want_arrays(cs: list[Case]) -> tuple[np.ndarray, np.ndarray]:
    """``(values, scales)`` of ``cs`` as float arrays of shape ``(len(cs), n_outputs)``."""
    vals = np.array([[float(v) for v in c.values] for c in cs], dtype=np.float64)
    scales = np.array([[float(s) for s in c.scales] for c in cs], dtype=np.float64)
    return vals, scales


def scaled_error(got: np.ndarray, want: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``|got - want| / scale`` elementwise; 0 where equal, ``inf`` for a NaN or a missed exact value.

    ``want`` is exact where it is infinite or where ``scale == 0`` (a locally constant
    zero): anything else than that value is an infinite error.
    """
    got = np.asarray(got, dtype=np.float64)
    with np.errstate(all="ignore"):
        err = np.abs(got - want) / scale
    exact = np.isinf(want) | (scale == 0) | np.isinf(scale)
    err = np.where(exact, np.where(got == want, 0.0, np.inf), err)
    err = np.where(got == want, 0.0, err)
    return np.where(np.isnan(got), np.inf, err)


def relative_error(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """``|got - want| / |want|`` elementwise (0 where equal, ``inf`` against an exact 0)."""
    got = np.asarray(got, dtype=np.float64)
    with np.errstate(all="ignore"):
        err = np.abs(got - want) / np.abs(want)
    err = np.where(got == want, 0.0, err)
    return np.where(np.isnan(err), np.inf, err)


def ulp_error(got: float, want: str) -> float:
    """``|got - want| / ulp(want)`` with ``want`` the decimal string (exact to its digits).

    A correctly rounded result is at most 0.5; an infinite ``want`` is 0 or ``inf``.
    """
    w = float(want)
    if not math.isfinite(w) or not math.isfinite(got):
        return 0.0 if got == w else math.inf
    with mpmath.workdps(DIGITS + 10):
        return float(abs(mpmath.mpf(got) - mpmath.mpf(want)) / math.ulp(w))
