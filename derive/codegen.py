"""Emit plain-numpy Python modules and a C99 header/source from derived expressions.

The input is a :class:`Module` (a topic) holding :class:`Func` objects whose
bodies are sympy expressions.  Rendering is a pure function of the sympy
expressions and the sympy version, so the output is byte-for-byte
deterministic.  Common subexpressions are hoisted with ``sympy.cse`` (canonical
order) into ``_t0, _t1, ...`` temporaries, identically for Python and C, so the
two back ends evaluate the same sequence of operations.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import sympy
import sympy.printing.precedence
from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from .symbols import DESCRIPTIONS, ratio_inf, sub_sq

__all__ = ["Func", "Module", "render_python", "render_c", "render_kernels", "kernel_name", "input_hash"]

WIDTH = 88


@dataclass(frozen=True)
class Func:
    """One generated function.

    kind:
      ``"scalar"``  one expression, returns an array of the broadcast shape;
      ``"poly"``    coefficients, highest power first, stacked on a new last axis;
      ``"tuple"``   several expressions returned as a tuple of arrays.
    """

    name: str
    args: tuple[sympy.Symbol, ...]
    kind: str
    exprs: tuple[sympy.Expr, ...]
    summary: str
    equations: str
    math: tuple[str, ...] = ()
    notes: str = ""
    returns: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        assert self.kind in ("scalar", "poly", "tuple"), self.kind
        if self.kind == "scalar":
            assert len(self.exprs) == 1
        for e in self.exprs:
            extra = sympy.sympify(e).free_symbols - set(self.args)
            assert not extra, f"{self.name}: free symbols {extra} not in args"


@dataclass(frozen=True)
class Module:
    name: str
    generator: str
    title: str
    doc: str
    inputs: tuple[sympy.Expr, ...]
    funcs: tuple[Func, ...] = field(default_factory=tuple)


def input_hash(exprs: tuple[sympy.Expr, ...] | list[sympy.Expr]) -> str:
    """sha256 of the srepr of the symbolic inputs (the cost expressions)."""
    text = "\n".join(sympy.srepr(e) for e in exprs)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# --------------------------------------------------------------------------- printers


class _PyPrinter(NumPyPrinter):
    def _print_Max(self, expr):  # elementwise, broadcasting
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"numpy.maximum({out}, {a})"
        return out

    def _print_Min(self, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"numpy.minimum({out}, {a})"
        return out

    def _print_ratio_inf(self, expr):
        a, b = (self._print(x) for x in expr.args)
        return f"_ratio_inf({a}, {b})"

    def _print_signed(self, expr):
        a, x = (self._print(y) for y in expr.args)
        return f"numpy.where({a} == 0, 0.0, numpy.copysign({x}, {a}))"

    def _print_sub_sq(self, expr):
        return "_sub_sq({}, {}, {})".format(*(self._print(x) for x in expr.args))


class _CPrinter(C99CodePrinter):
    def _print_ratio_inf(self, expr):
        a, b = (self._print(x) for x in expr.args)
        return f"dualopt_ratio_inf({a}, {b})"

    def _print_signed(self, expr):
        a, x = (self._print(y) for y in expr.args)
        return f"(({a}) == 0 ? 0.0 : copysign({x}, {a}))"

    def _print_sub_sq(self, expr):
        return "dualopt_sub_sq({}, {}, {})".format(*(self._print(x) for x in expr.args))


class _KernelPrinter(PythonCodePrinter):
    """Scalar Python: arithmetic, ``**`` with integer exponents, ``math.sqrt``; helpers below."""

    def _print_Max(self, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"_maximum({out}, {a})"
        return out

    def _print_Min(self, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"_minimum({out}, {a})"
        return out

    def _print_ratio_inf(self, expr):
        a, b = (self._print(x) for x in expr.args)
        return f"_ratio_inf({a}, {b})"

    def _print_signed(self, expr):
        a, x = (self._print(y) for y in expr.args)
        return f"_signed({a}, {x})"

    def _print_sub_sq(self, expr):
        return "_sub_sq({}, {}, {})".format(*(self._print(x) for x in expr.args))

    def _print_Pow(self, expr, rational=False):
        # x**3, x**4, ...: a float exponent, so numba calls pow() like numpy and CPython do
        # (an integer exponent would be expanded into multiplications, rounded differently).
        e = expr.exp
        if e.is_Integer and abs(int(e)) >= 3:
            base = self.parenthesize(expr.base, sympy.printing.precedence.PRECEDENCE["Pow"])
            ex = float(e)
            return f"{base}**{ex!r}" if ex > 0 else f"{base}**({ex!r})"
        return super()._print_Pow(expr, rational=rational)


_PY = _PyPrinter({"fully_qualified_modules": True})
_KP = _KernelPrinter({"fully_qualified_modules": True})
_C = _CPrinter()


def _cse(exprs: tuple[sympy.Expr, ...]):
    return sympy.cse(
        [sympy.sympify(e) for e in exprs],
        symbols=sympy.numbered_symbols("_t", real=True),
        order="canonical",
    )


def _uses_ratio(exprs) -> bool:
    return any(sympy.sympify(e).has(ratio_inf) for e in exprs)


def _uses_sub_sq(exprs) -> bool:
    return any(sympy.sympify(e).has(sub_sq) for e in exprs)


# --------------------------------------------------------------------------- wrapping


def _split_top(code: str, ops: tuple[str, ...]) -> list[str]:
    """Split ``code`` before top-level binary operators in ``ops``."""
    parts, depth, start, i = [], 0, 0, 0
    while i < len(code):
        ch = code[i]
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif depth == 0 and i > 0:
            for op in ops:
                if code.startswith(op, i):
                    parts.append(code[start:i])
                    start = i + 1  # keep the operator with the next part
                    i += len(op) - 1
                    break
        i += 1
    parts.append(code[start:])
    return [p.strip() for p in parts if p.strip()]


def _wrap_assign(lhs: str, code: str, indent: str) -> list[str]:
    line = f"{indent}{lhs}{code}"
    if len(line) <= WIDTH:
        return [line]
    parts = _split_top(code, (" + ", " - "))
    if len(parts) == 1:
        parts = _split_top(code, (" * ",))
    if len(parts) == 1:
        return [line]
    out = [f"{indent}{lhs}("]
    for p in parts:
        out.append(f"{indent}    {p}")
    out.append(f"{indent})")
    return out


# --------------------------------------------------------------------------- python




def _py_docstring(f: Func, indent: str = "    ") -> list[str]:
    lines = [f"{f.summary} {f.equations}".strip(), ""]
    if f.math:
        lines.append(".. math::")
        lines.append("")
        for m in f.math:
            lines.append(f"    {m}")
        lines.append("")
        lines.append(
            r"Notation: :math:`\epsilon` = free_err, :math:`g` = Pbc_z, :math:`c` = zPccz."
        )
        lines.append("")
    lines += ["Parameters", "----------"]
    for a in f.args:
        lines.append(f"{a.name} : array_like")
        lines.append(f"    {DESCRIPTIONS[a.name]}")
    lines += ["", "Returns", "-------"]
    if f.kind == "scalar":
        name, desc = f.returns[0] if f.returns else ("value", "")
        lines.append(f"{name} : numpy.ndarray")
        lines.append(f"    {desc} Shape: broadcast of the inputs.")
    elif f.kind == "poly":
        deg = len(f.exprs) - 1
        name, desc = f.returns[0] if f.returns else ("coeffs", "")
        lines.append(f"{name} : numpy.ndarray")
        lines.append(
            f"    {desc} Shape: broadcast of the inputs + ({deg + 1},), highest "
            "power first (numpy.roots order)."
        )
    else:
        for name, desc in f.returns:
            lines.append(f"{name} : numpy.ndarray")
            lines.append(f"    {desc} Shape: broadcast of the inputs.")
    if f.notes:
        lines += ["", "Notes", "-----"]
        lines += f.notes.strip("\n").split("\n")
    body = [f'{indent}r"""{lines[0]}']
    for ln in lines[1:]:
        body.append(f"{indent}{ln}".rstrip())
    body.append(f'{indent}"""')
    return body


def _py_func(f: Func) -> list[str]:
    out = [f"def {f.name}("]
    for a in f.args:
        out.append(f"    {a.name}: ArrayLike,")
    if f.kind == "tuple":
        rt = "tuple[" + ", ".join(["NDArray[numpy.float64]"] * len(f.exprs)) + "]"
    else:
        rt = "NDArray[numpy.float64]"
    out.append(f") -> {rt}:")
    out += _py_docstring(f)
    for a in f.args:
        out.append(f"    {a.name} = numpy.asarray({a.name}, dtype=numpy.float64)")
    shapes = ", ".join(f"{a.name}.shape" for a in f.args)
    line = f"    _shape = numpy.broadcast_shapes({shapes})"
    if len(line) <= WIDTH:
        out.append(line)
    else:
        out.append("    _shape = numpy.broadcast_shapes(")
        out += [f"        {a.name}.shape," for a in f.args]
        out.append("    )")
    repl, reduced = _cse(f.exprs)
    for sym, sub in repl:
        out += _wrap_assign(f"{sym.name} = ", _PY.doprint(sub), "    ")
    names = []
    for i, e in enumerate(reduced):
        nm = f"_r{i}"
        names.append(nm)
        out += _wrap_assign(f"{nm} = ", _PY.doprint(e), "    ")
    if f.kind == "scalar":
        out.append(f"    return _full({names[0]}, _shape)")
    elif f.kind == "poly":
        out.append("    return numpy.stack(")
        out.append("        [" + ", ".join(f"_full({n}, _shape)" for n in names) + "],")
        out.append("        axis=-1,")
        out.append("    )")
    else:
        out.append("    return (" + ", ".join(f"_full({n}, _shape)" for n in names) + ")")
    # long stack/return lines: re-wrap simply
    fixed = []
    for ln in out:
        if len(ln) > WIDTH and ln.lstrip().startswith(("[_full", "return (_full")):
            ind = ln[: len(ln) - len(ln.lstrip())]
            opener = "[" if ln.lstrip().startswith("[") else "return ("
            closer = "]," if opener == "[" else ")"
            fixed.append(ind + opener)
            inner = ln.lstrip()[len(opener):].rstrip(",")[:-1]
            for item in inner.split(", _full"):
                item = item if item.startswith("_full") else "_full" + item
                fixed.append(ind + "    " + item + ",")
            fixed.append(ind + closer)
        else:
            fixed.append(ln)
    return fixed


_PY_HELPERS_FULL = '''
def _full(x: ArrayLike, shape: tuple[int, ...]) -> NDArray[numpy.float64]:
    """Materialise ``x`` as a float64 array of ``shape`` (broadcasting constants)."""
    return numpy.array(numpy.broadcast_to(x, shape), dtype=numpy.float64)
'''

_PY_HELPERS_RATIO = '''
def _ratio_inf(num: ArrayLike, den: ArrayLike) -> NDArray[numpy.float64]:
    """``num/den``; ``den == 0`` gives ``+inf`` if ``num > 0`` and ``0`` if ``num == 0``."""
    num, den = numpy.broadcast_arrays(
        numpy.asarray(num, dtype=numpy.float64), numpy.asarray(den, dtype=numpy.float64)
    )
    out = numpy.where(num > 0, numpy.inf, 0.0)
    numpy.divide(num, den, out=out, where=den != 0)
    return out
'''

#: Veltkamp's splitting constant 2**27 + 1: ``hi = t - (t - x)`` with ``t = C*x`` keeps 26 bits of x.
_SPLIT = 134217729.0
#: The steps of :class:`derive.golden_conditioning.sub_sq` (Dekker's TwoProduct twice): one text
#: for the numpy helper and the scalar kernel, which must give the same bits.
_SUB_SQ_BODY = f"""    t = {_SPLIT!r} * x
    xh = t - (t - x)
    xl = x - xh
    s = x * x
    es = ((xh * xh - s) + 2.0 * (xh * xl)) + xl * xl
    t = {_SPLIT!r} * a
    ah = t - (t - a)
    al = a - ah
    t = {_SPLIT!r} * s
    sh = t - (t - s)
    sl = s - sh
    q = a * s
    eq = ((ah * sh - q) + ah * sl + al * sh) + al * sl
    out = (c - q) - (eq + a * es)"""

_PY_HELPERS_SUB_SQ = '''
def _sub_sq(c: ArrayLike, a: ArrayLike, x: ArrayLike) -> NDArray[numpy.float64]:
    """``c - a*x**2`` from exact parts (Dekker's TwoProduct): accurate however much it cancels.

    ``x*x = s + es`` and ``a*s = q + eq`` exactly; ``c - q`` is exact where it cancels
    (Sterbenz); what remains is rounded once.  Where the splitting overflows (``x*x`` or
    ``|a|`` beyond about 1e300) the plain expression is returned.
    """
    c, a, x = (numpy.asarray(v, dtype=numpy.float64) for v in (c, a, x))
    with numpy.errstate(over="ignore", invalid="ignore"):
        out = _sub_sq_parts(c, a, x)
        return numpy.where(numpy.isfinite(out), out, c - a * (x * x))


def _sub_sq_parts(c: NDArray[numpy.float64], a: NDArray[numpy.float64],
                  x: NDArray[numpy.float64]) -> NDArray[numpy.float64]:
''' + _SUB_SQ_BODY + "\n    return out\n"


def header_lines(generator: str, digest: str, comment: str) -> list[str]:
    return [
        f"{comment} Generated by {generator} -- DO NOT EDIT.",
        f"{comment} Regenerate with `python -m derive --write`; "
        "`python -m derive --check` verifies.",
        f"{comment} sympy {sympy.__version__}",
        f"{comment} sha256 of symbolic inputs (srepr of the cost expressions): {digest}",
    ]


def render_python(mod: Module) -> str:
    digest = input_hash(mod.inputs)
    lines = header_lines(mod.generator, digest, "#")
    lines.append('r"""' + mod.title)
    lines.append("")
    lines += mod.doc.strip("\n").split("\n")
    lines.append('"""')
    lines.append("")
    lines.append("from __future__ import annotations")
    lines.append("")
    lines.append("import numpy")
    lines.append("from numpy.typing import ArrayLike, NDArray")
    lines.append("")
    lines.append("__all__ = [")
    for f in mod.funcs:
        lines.append(f'    "{f.name}",')
    lines.append("]")
    lines.append("")
    text = "\n".join(lines) + "\n" + _PY_HELPERS_FULL
    if any(_uses_ratio(f.exprs) for f in mod.funcs):
        text += "\n" + _PY_HELPERS_RATIO
    if any(_uses_sub_sq(f.exprs) for f in mod.funcs):
        text += "\n" + _PY_HELPERS_SUB_SQ
    for f in mod.funcs:
        text += "\n\n" + "\n".join(_py_func(f)) + "\n"
    return text


# --------------------------------------------------------------------------- C


def c_name(mod: Module, f: Func) -> str:
    return f"dualopt_{mod.name}_{f.name}"


def c_signature(mod: Module, f: Func) -> str:
    args = ", ".join(f"double {a.name}" for a in f.args)
    if f.kind == "scalar":
        return f"double {c_name(mod, f)}({args})"
    return f"void {c_name(mod, f)}({args}, double *out)"


def _c_comment(mod: Module, f: Func) -> list[str]:
    out = [f"/* {mod.name}.{f.name}: {f.summary} {f.equations}"]
    if f.kind == "poly":
        out.append(f" * out[0..{len(f.exprs) - 1}]: coefficients, highest power first.")
    elif f.kind == "tuple":
        names = ", ".join(n for n, _ in f.returns)
        out.append(f" * out[0..{len(f.exprs) - 1}]: {names}.")
    out.append(" */")
    return out


def _c_body(mod: Module, f: Func) -> list[str]:
    out = [c_signature(mod, f) + " {"]
    used = set().union(*(sympy.sympify(e).free_symbols for e in f.exprs))
    for a in f.args:
        if a not in used:
            out.append(f"    (void){a.name};  /* unused: uniform signature */")
    repl, reduced = _cse(f.exprs)
    for sym, sub in repl:
        out += _wrap_assign(f"const double {sym.name} = ", _C.doprint(sub) + ";", "    ")
    if f.kind == "scalar":
        out += _wrap_assign("return ", _C.doprint(reduced[0]) + ";", "    ")
    else:
        for i, e in enumerate(reduced):
            out += _wrap_assign(f"out[{i}] = ", _C.doprint(e) + ";", "    ")
    out.append("}")
    # the wrapper puts ';' inside the parenthesised block; move it out
    fixed = []
    for ln in out:
        fixed.append(ln)
    return _fix_c_semicolons(fixed)


def _fix_c_semicolons(lines: list[str]) -> list[str]:
    out: list[str] = []
    for ln in lines:
        if ln.strip() == ")" and out and out[-1].endswith(";"):
            out[-1] = out[-1][:-1]
            out.append(ln + ";")
        else:
            out.append(ln)
    return out


_C_RATIO = """static inline double dualopt_ratio_inf(double num, double den) {
    /* num/den; den == 0 gives +inf if num > 0 and 0 if num == 0. */
    if (den != 0.0) {
        return num / den;
    }
    return num > 0.0 ? INFINITY : 0.0;
}
"""
_C_SUB_SQ = f"""static inline double dualopt_sub_sq(double c, double a, double x) {{
    /* c - a*x*x from exact parts (Dekker's TwoProduct, Veltkamp's split): accurate however
       much it cancels; the plain expression where the splitting overflows. */
    double t = {_SPLIT!r} * x;
    double xh = t - (t - x), xl = x - xh;
    double s = x * x;
    double es = ((xh * xh - s) + 2.0 * (xh * xl)) + xl * xl;
    double ah, al, sh, sl, q, eq, out;
    t = {_SPLIT!r} * a;
    ah = t - (t - a);
    al = a - ah;
    t = {_SPLIT!r} * s;
    sh = t - (t - s);
    sl = s - sh;
    q = a * s;
    eq = ((ah * sh - q) + ah * sl + al * sh) + al * sl;
    out = (c - q) - (eq + a * es);
    return isfinite(out) ? out : c - a * (x * x);
}}
"""



def render_c(mods: list[Module], stem: str, generator: str) -> tuple[str, str]:
    """Return ``(header_text, source_text)`` for all modules."""
    allin: list[sympy.Expr] = []
    for m in mods:
        allin += list(m.inputs)
    digest = input_hash(allin)
    guard = stem.upper() + "_H"
    h = header_lines(generator, digest, "//")
    h += [
        "//",
        "// C99 versions of the functions in dualopt/_generated/*.py (same names,",
        "// prefixed dualopt_<module>_). Scalar in, scalar out; functions returning",
        "// several values write them to out[]. Link with -lm.",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
    ]
    src = header_lines(generator, digest, "//")
    src += ["", "#include <math.h>", "", f'#include "{stem}.h"', "", _C_RATIO, _C_SUB_SQ]
    for m in mods:
        h.append(f"/* ---- {m.name}: {m.title} */")
        src.append(f"/* ---- {m.name}: {m.title} */")
        src.append("")
        for f in m.funcs:
            h += _c_comment(m, f)
            h.append(c_signature(m, f) + ";")
            h.append("")
            src += _c_body(m, f)
            src.append("")
    h += ["#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
    return "\n".join(h), "\n".join(src)


# --------------------------------------------------------------------------- scalar kernels


def kernel_name(mod: Module, f: Func) -> str:
    """Name of ``mod.f`` in the scalar-kernel module: ``<module>_<function>``."""
    return f"{mod.name}_{f.name}"


_KERNEL_HELPERS = '''
def _maximum(a: float, b: float) -> float:
    """``numpy.maximum`` on scalars: NaN if either argument is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


def _minimum(a: float, b: float) -> float:
    """``numpy.minimum`` on scalars: NaN if either argument is NaN."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


def _ratio_inf(num: float, den: float) -> float:
    """``num/den``; ``den == 0`` gives ``+inf`` if ``num > 0`` and ``0`` if ``num == 0``."""
    if den != 0.0:
        return num / den
    return math.inf if num > 0.0 else 0.0


def _signed(a: float, x: float) -> float:
    """``sign(a) * x`` for ``x >= 0``, exactly ``0.0`` where ``a == 0`` (never ``0 * inf``)."""
    if a == 0.0:
        return 0.0
    return math.copysign(x, a)
'''

_KERNEL_HELPERS += '''

def _sub_sq(c: float, a: float, x: float) -> float:
    """``c - a*x**2`` from exact parts (Dekker's TwoProduct): the numpy module's ``_sub_sq``, same steps."""
''' + _SUB_SQ_BODY + "\n    return out if math.isfinite(out) else c - a * (x * x)\n"


#: The helpers above, in the order they are defined (``dualopt.compiled`` jit-compiles them first).
KERNEL_HELPERS = ("_maximum", "_minimum", "_ratio_inf", "_signed", "_sub_sq")


def _kernel_docstring(mod: Module, f: Func) -> list[str]:
    lines = [f"{f.summary} {f.equations}".strip(), ""]
    lines.append(f"Scalar version of :func:`dualopt._generated.{mod.name}.{f.name}` (same")
    lines.append("expressions, same common subexpressions, same order of operations).")
    lines += ["", "Parameters", "----------"]
    for a in f.args:
        lines.append(f"{a.name} : float")
        lines.append(f"    {DESCRIPTIONS[a.name]}")
    lines += ["", "Returns", "-------"]
    if f.kind == "scalar":
        name, desc = f.returns[0] if f.returns else ("value", "")
        lines.append(f"{name} : float")
        lines.append(f"    {desc}")
    elif f.kind == "poly":
        name, desc = f.returns[0] if f.returns else ("coeffs", "")
        lines.append(f"{name} : tuple of {len(f.exprs)} float")
        lines.append(f"    {desc} Highest power first.")
    else:
        for name, desc in f.returns:
            lines.append(f"{name} : float")
            lines.append(f"    {desc}")
    body = [f'    r"""{lines[0]}']
    for ln in lines[1:]:
        body.append(f"    {ln}".rstrip())
    body.append('    """')
    return body


def _kernel_func(mod: Module, f: Func) -> list[str]:
    sig = ", ".join(f"{a.name}: float" for a in f.args)
    if f.kind == "scalar":
        rt = "float"
    else:
        rt = "tuple[" + ", ".join(["float"] * len(f.exprs)) + "]"
    head = f"def {kernel_name(mod, f)}({sig}) -> {rt}:"
    if len(head) <= WIDTH:
        out = [head]
    else:
        out = [f"def {kernel_name(mod, f)}("]
        out += [f"    {a.name}: float," for a in f.args]
        out.append(f") -> {rt}:")
    out += _kernel_docstring(mod, f)
    repl, reduced = _cse(f.exprs)
    for sym, sub in repl:
        out += _wrap_assign(f"{sym.name} = ", _KP.doprint(sub), "    ")
    if f.kind == "scalar":
        out += _wrap_assign("return ", _KP.doprint(reduced[0]), "    ")
        # a constant expression (e.g. 0) still returns a float
        if out[-1].strip() in ("return 0", "return 1", "return 2"):
            out[-1] = out[-1] + ".0"
        return out
    names = []
    for i, e in enumerate(reduced):
        nm = f"_r{i}"
        names.append(nm)
        code = _KP.doprint(e)
        if sympy.sympify(e).is_Number:
            code = repr(float(e))
        out += _wrap_assign(f"{nm} = ", code, "    ")
    ret = "    return (" + ", ".join(names) + ")"
    if len(ret) <= WIDTH:
        out.append(ret)
    else:
        out.append("    return (")
        out += [f"        {n}," for n in names]
        out.append("    )")
    return out


def render_kernels(mods: list[Module], generator: str) -> str:
    """Plain scalar Python of every function of ``mods`` (the third target, besides numpy and C99).

    One module of ``float -> float`` functions named ``<module>_<function>``:
    only arithmetic, integer powers, ``math.sqrt`` / ``math.copysign`` and four
    small helpers (:data:`KERNEL_HELPERS`). They run as they are in CPython
    and compile unchanged with ``numba.njit`` (``dualopt.compiled``), so the
    compiled engine evaluates the same sympy expressions as the numpy code,
    never a second transcription.
    """
    allin: list[sympy.Expr] = []
    for m in mods:
        allin += list(m.inputs)
    digest = input_hash(allin)
    lines = header_lines(generator, digest, "#")
    lines += [
        'r"""Scalar kernels of the derived functions (the compiled engine\'s source).',
        "",
        "Every function of ``dualopt._generated.<module>`` as a plain scalar Python",
        "function ``<module>_<function>(float, ...)``: same sympy expressions, same",
        "common subexpressions and order of operations as the numpy and C99 targets.",
        "Poly and tuple functions return tuples of floats. No numpy: the functions",
        "run in CPython (where a division by zero raises ``ZeroDivisionError``) and",
        "compile unchanged with ``numba.njit(error_model='numpy')`` (IEEE results, as",
        "numpy), see :mod:`dualopt.compiled`.",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "import math",
        "",
        "__all__ = [",
    ]
    for m in mods:
        for f in m.funcs:
            lines.append(f'    "{kernel_name(m, f)}",')
    lines += ["]", "", "#: ``(module, function) -> kernel name`` for every kernel.", "KERNELS = {"]
    for m in mods:
        for f in m.funcs:
            lines.append(f'    ("{m.name}", "{f.name}"): "{kernel_name(m, f)}",')
    lines += ["}", "", "#: Helper functions the kernels call (jit-compiled first by dualopt.compiled).",
              "HELPERS = (" + ", ".join(f'"{h}"' for h in KERNEL_HELPERS) + ")", ""]
    text = "\n".join(lines) + "\n" + _KERNEL_HELPERS
    for m in mods:
        text += f"\n\n# ---- {m.name}: {m.title}\n"
        for f in m.funcs:
            text += "\n\n" + "\n".join(_kernel_func(m, f)) + "\n"
    return text
