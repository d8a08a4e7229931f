"""``dualopt bench``: the benchmark suite, measured side by side in one process.

The cases live in ``benchmarks/cases.py`` of the source tree (a plain
script, see its docstring for why not pytest-benchmark); this module finds
and runs them, prints the table and writes ``bench.json``::

    dualopt bench                 # full suite (about a minute on two cores)
    dualopt bench --quick         # small sizes, < 20 s
    dualopt bench --out bench.json --cases path/to/cases.py
    dualopt bench --compile-times # also: every law's specialisation compiled from an empty cache, then loaded

Every case reports its size (runs, steps), the wall time, the time per
run-step (or per problem), the reference it is compared with -- measured in
the same run, on the same machine -- and the ratio. Targets of issue 8 are
shown with "met" / "NOT met"; absolute times on a shared two-core machine
are noisy, so the ratios are the numbers to quote.
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from dualopt.errors import ConfigError


@dataclass
class CaseResult:
    """One row of the benchmark table.

    Attributes
    ----------
    case : str
        Name of the case.
    runs, steps : int
        Batch size and number of steps (``steps = 1`` for per-problem cases).
    seconds : float
        Wall time of the timed part (median of the repeats).
    per_unit_us : float
        Microseconds per run-step (or per problem / per step, see ``unit``).
    unit : str
    reference : str or None
        Name of the case it is compared with.
    ratio : float or None
        ``reference.per_unit_us / per_unit_us`` (how many times faster), or
        for ``lower_is_better=False`` cases the plain value.
    target : str
        The target of the issue, as text ("<= 0.5 us", ">= 1000x", ...).
    met : bool or None
        Whether the target is met (None when the case has none).
    notes : dict
        Anything else (check results, repeats, memory recorded, ...).
    """

    case: str
    runs: int
    steps: int
    seconds: float
    per_unit_us: float
    unit: str = "us/run-step"
    reference: str | None = None
    ratio: float | None = None
    target: str = ""
    met: bool | None = None
    notes: dict = field(default_factory=dict)


def timed(fn, repeat: int = 1, warmup: int = 0, clock=time.perf_counter):
    """Median time of ``repeat`` calls of ``fn()`` after ``warmup`` calls; returns ``(seconds, last value)``.

    The median, not the best: a best-of hides the machine's noise and flatters
    whichever side happened to get a quiet moment. ``clock`` is the wall clock by
    default; ``time.process_time`` gives the CPU time of this process (all its
    threads), which on a loaded machine does not count the time other processes
    had the cores.
    """
    out = None
    for _ in range(warmup):
        out = fn()
    times = []
    for _ in range(max(1, repeat)):
        t = clock()
        out = fn()
        times.append(clock() - t)
    times.sort()
    mid = len(times) // 2
    return (times[mid] if len(times) % 2 else 0.5 * (times[mid - 1] + times[mid])), out


def children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished children, e.g. a sweep's worker processes once
    their pool has shut down."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def find_cases(path: str | Path | None = None) -> Path:
    """``benchmarks/cases.py`` next to the package (source checkout), or ``path``."""
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError("--cases", f"no such file: {p}")
        return p
    here = Path(__file__).resolve().parent.parent / "benchmarks" / "cases.py"
    if here.is_file():
        return here
    cwd = Path.cwd() / "benchmarks" / "cases.py"
    if cwd.is_file():
        return cwd
    raise ConfigError("--cases", "benchmarks/cases.py not found: run from a source checkout or pass --cases")


def load_cases(path: Path):
    """Import the cases file as a module (it defines ``run_all(quick, log) -> list[CaseResult]``)."""
    spec: Any = importlib.util.spec_from_file_location("dualopt_benchmark_cases", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    if not hasattr(mod, "run_all"):
        raise ConfigError("--cases", f"{path} defines no run_all(quick, log)")
    return mod


def machine() -> dict:
    """What the numbers were measured on."""
    import numpy as np

    info: dict[str, object] = {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "python": sys.version.split()[0], "numpy": np.__version__}
    try:
        info["cpu_affinity"] = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        pass
    try:
        info["loadavg_1min"] = os.getloadavg()[0]
    except OSError:
        pass
    try:
        import casadi

        info["casadi"] = getattr(casadi, "__version__")  # casadi's stubs do not declare it
    except ImportError:
        pass
    return info


def _fmt(x, spec=".3g"):
    if x is None:
        return "-"
    if isinstance(x, float):
        return format(x, spec)
    return str(x)


def format_table(results: list[CaseResult]) -> str:
    """The plain-text table printed by ``dualopt bench``."""
    head = ["case", "runs", "steps", "time/unit", "unit", "reference", "ratio", "target", "met"]
    rows = []
    for r in results:
        met = "-" if r.met is None else ("met" if r.met else "NOT met")
        ratio = "-" if r.ratio is None else f"{r.ratio:.3g}x"
        rows.append([r.case, str(r.runs), str(r.steps), _fmt(r.per_unit_us), r.unit, r.reference or "-", ratio,
                     r.target or "-", met])
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    return "\n".join(out)


def run_bench(quick: bool = False, out: str | Path | None = "bench.json", cases: str | Path | None = None,
              log=None, compile_times: bool = False) -> dict:
    """Run the benchmark cases; write ``out`` (JSON) and return its content.

    Parameters
    ----------
    quick : bool
        Small sizes (< 20 s), for smoke tests.
    out : path or None
        Where to write the JSON document (None: don't write).
    cases : path, optional
        A cases file other than ``benchmarks/cases.py``.
    log : callable, optional
        ``log(str)`` for progress lines (default: stderr).
    compile_times : bool
        Also compile every law's specialisation of the compiled engine with an
        empty disk cache and load it in a fresh process (a few minutes).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    mod = load_cases(find_cases(cases))
    t0 = time.perf_counter()
    results = mod.run_all(quick=quick, log=log, **({"compile_times": True} if compile_times else {}))
    if not quick:
        results += reproduce_timings(log)
    doc = {
        "suite": "dualopt bench", "quick": bool(quick), "cases_file": str(find_cases(cases).name),
        "machine": machine(), "wall_seconds": time.perf_counter() - t0,
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "results": [asdict(r) for r in results],
    }
    doc = json.loads(json.dumps(doc, default=_json_default))  # plain JSON types only
    if out is not None:
        from dualopt.atomic import write_json

        write_json(out, doc, indent=1)
    doc["table"] = format_table(results)
    return doc


#: issue 15's limits for ``dualopt reproduce --all`` on two cores: (extra arguments, row name, limit in seconds)
REPRODUCE_LIMITS: tuple[tuple[list[str], str, float], ...] = (
    (["--no-sensitivity"], "reproduce-defaults", 15.0), ([], "reproduce-sensitivity", 90.0))


def reproduce_timings(log, repeat: int = 3, ids: list[str] | None = None) -> list[CaseResult]:
    """Median wall time of ``dualopt reproduce --all`` at the defaults and with the sweep (fresh processes).

    Each repeat is a new process into a new folder, as a user runs it (imports
    and figure drawing included); the median of ``repeat`` runs is reported, the
    sweep's ratio is against the defaults measured beside it. ``ids`` replaces
    ``--all`` (for a quick test of the row).
    """
    import subprocess
    import tempfile

    which = ids if ids else ["--all"]
    rows = []
    for extra, name, limit in REPRODUCE_LIMITS:
        cmd = [sys.executable, "-m", "dualopt", "reproduce", *which, "--no-progress", *extra]
        codes: list[int] = []

        def once():
            with tempfile.TemporaryDirectory() as tmp:
                proc = subprocess.run([*cmd, "--out", tmp], capture_output=True, text=True,
                                      env=dict(os.environ, MPLBACKEND="Agg"))
                codes.append(proc.returncode)

        dt, _ = timed(once, repeat=repeat)
        ok = all(c == 0 for c in codes)
        log(f"  {name}: median {dt:.1f} s of {len(codes)} runs (exit codes {codes})")
        rows.append(CaseResult(name, 1, 1, dt, dt * 1e6, "us (wall)", target=f"<= {limit:g} s",
                               met=ok and dt <= limit, notes={"repeats": len(codes), "exit_codes": codes,
                                                             "command": " ".join(["dualopt", *cmd[3:]])}))
    base = rows[0]
    rows[1].reference, rows[1].ratio = base.case, base.per_unit_us / rows[1].per_unit_us
    return rows


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def cmd_bench(args) -> int:
    """``dualopt bench [--quick] [--out bench.json]``."""
    if args.out is not None:
        from dualopt.atomic import check_output

        check_output(args.out, "--out")
    doc = run_bench(quick=args.quick, out=args.out, cases=args.cases,
                    compile_times=getattr(args, "compile_times", False))
    m = doc["machine"]
    print(f"dualopt bench{' --quick' if args.quick else ''}: {m['cpu_count']} cores, {m['processor']}, "
          f"numpy {m['numpy']}, load {m.get('loadavg_1min', float('nan')):.2f}; "
          f"{doc['wall_seconds']:.1f} s")
    print(doc["table"])
    if args.out:
        print(f"wrote {args.out}")
    return 0


def register_cli(subparsers) -> None:
    """Add ``dualopt bench`` to the CLI."""
    p = subparsers.add_parser("bench", help="run the benchmark suite (table + bench.json)")
    p.add_argument("--quick", action="store_true", help="small sizes (< 20 s)")
    p.add_argument("--out", default="bench.json", help="JSON output (default: bench.json)")
    p.add_argument("--cases", default=None, help="cases file (default: benchmarks/cases.py of the checkout)")
    p.add_argument("--compile-times", action="store_true",
                   help="also compile every law's specialisation from an empty cache, then load it (minutes)")
    p.set_defaults(func=cmd_bench)
