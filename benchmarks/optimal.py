"""The Bellman-optimal dual control (issue 19): DP solve time and the whole ``ext-optimal-integrator`` study.

``dualopt bench`` calls :func:`cases` (hooked into ``benchmarks/cases.py``):

* ``optimal-dp-T100``: :func:`dualopt.optimal.solve` for T = 100 on the default grid (numba quadrature when
  numba is importable), target <= 20 s on 2 cores;
* ``optimal-dp-T10-numpy`` / ``optimal-dp-T10``: the same grid for T = 10 on the numpy expectation and on
  the compiled one, side by side (their ratio);
* ``optimal-dp-penalty-T10``: ``solve(10, PENALTY_GRID, penalty=True)``, the loss with an input penalty
  (the 3-D tables, 40 gamma nodes; no target: its cost is stated beside the 2-D rows);
* ``ext-optimal-integrator``: the whole study (default parameters, the sweeps on the ``processes``
  executor, one worker per core), target <= 10 minutes on 2 cores.

Quick mode (``dualopt bench --quick``, a smoke test) times the T = 3 solve on both engines only.

Run alone: ``python benchmarks/optimal.py [--quick] [--out DIR]``; ``--out`` also writes the timed study's
``ext-optimal-integrator.json`` and figure into DIR (the same run gives the tables and the timing).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

try:
    from dualopt.bench import CaseResult, timed
except ImportError:  # pragma: no cover - run as a script outside the package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dualopt.bench import CaseResult, timed

from dualopt import optimal

def _children_cpu() -> float:
    """CPU seconds of this process's finished children (the sweep's worker processes)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _points(grid: optimal.Grid) -> int:
    return grid.n_eta * grid.n_beta


def cases(log, quick: bool = False, out=None) -> list:
    """Bench rows of the DP and the study (see the module docstring); quick: the DP for T = 3 only.

    ``out``: a folder for the study's JSON and figure (written after its timing), or None.
    """
    grid = optimal.Grid()
    save, out = out, []
    optimal.solve(2, grid)  # compiles the quadrature loop (first used at n = 2) before timing: a one-off cost
    T = 3 if quick else 10
    sn, _ = timed(lambda: optimal.solve(T, grid, engine="numpy"))
    sc, _ = timed(lambda: optimal.solve(T, grid))
    unit, points = "us/grid-point-stage", _points(grid)
    engine = "compiled" if optimal._compiled_loop() is not None else "numpy"
    out.append(CaseResult(f"optimal-dp-T{T}-numpy", points, T, sn, sn / (T * points) * 1e6, unit))
    out.append(CaseResult(f"optimal-dp-T{T}", points, T, sc, sc / (T * points) * 1e6, unit,
                          reference=f"optimal-dp-T{T}-numpy", ratio=sn / sc, notes={"engine": engine}))
    log(f"  DP T={T}: numpy {sn:.2f} s, {engine} {sc:.2f} s (x{sn / sc:.1f})")
    if quick:
        log("  (quick: the T = 100 solve and the study are left out)")
        return out
    c0 = time.process_time()
    s100, sol = timed(lambda: optimal.solve(100, grid))
    cpu = time.process_time() - c0  # on a shared machine the wall time is mostly waiting: both are reported
    out.append(CaseResult("optimal-dp-T100", points, 100, s100, s100 / (100 * points) * 1e6, unit,
                          target="<= 20 s", met=s100 <= 20.0,
                          notes={"grid": optimal.grid_config(grid), "edge_hits": int(sol.edge_hits.sum()),
                                 "engine": engine, "cpu_s": cpu, "load_average": list(os.getloadavg())}))
    log(f"  DP T=100: {s100:.2f} s wall, {cpu:.2f} s CPU, load {os.getloadavg()[0]:.1f} (target <= 20 s)")
    pgrid = optimal.PENALTY_GRID
    c0 = time.process_time()
    sp, solp = timed(lambda: optimal.solve(10, pgrid, penalty=True))
    cpu = time.process_time() - c0
    ppoints = _points(pgrid) * pgrid.n_gamma
    out.append(CaseResult("optimal-dp-penalty-T10", ppoints, 10, sp, sp / (10 * ppoints) * 1e6, unit,
                          reference="optimal-dp-T10", ratio=sp / sc,
                          notes={"grid": optimal.grid_config(pgrid), "edge_hits": int(solp.edge_hits.sum()),
                                 "engine": engine, "cpu_s": cpu, "threads": solp._table.threads,
                                 "load_average": list(os.getloadavg())}))
    log(f"  DP with input penalty T=10: {sp:.2f} s wall, {cpu:.2f} s CPU (x{sp / sc:.0f} the 2-D T=10)")
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    c0, k0 = time.process_time(), _children_cpu()
    # the target is for 2 cores: the sweeps' chunks on a process per core (the results do not depend on it)
    st, outcome = timed(lambda: EXPERIMENTS["ext-optimal-integrator"].run(executor="processes"))
    out.append(CaseResult("ext-optimal-integrator", int(outcome.params["runs"]), 100, st, st, "s/study",
                          target="<= 600 s", met=st <= 600.0,
                          notes={"verdict": outcome.verdict.status, "seconds": outcome.data.get("seconds"),
                                 "cpu_s": time.process_time() - c0, "workers_cpu_s": _children_cpu() - k0,
                                 "load_average": list(os.getloadavg())}))
    log(f"  study: {st:.1f} s (target <= 600 s)")
    if save is not None:
        from dualopt.experiments.base import write_outcome

        log(f"  wrote {', '.join(str(p) for p in write_outcome(outcome, save))}")
    return out


if __name__ == "__main__":  # pragma: no cover
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="folder for the study's JSON and figure")
    a = ap.parse_args()
    for row in cases(print, quick=a.quick, out=a.out):
        print(row)
