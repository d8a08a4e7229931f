"""The Bellman-optimal dual control (issue 19): DP solve time and the whole ``ext-optimal-integrator`` study.

``dualopt bench`` calls :func:`cases` (hooked into ``benchmarks/cases.py``):

* ``optimal-dp-T100``: :func:`dualopt.optimal.solve` for T = 100 on the default grid (numba quadrature when
  numba is importable), target <= 20 s on 2 cores;
* ``optimal-dp-T10-numpy`` / ``optimal-dp-T10``: the same grid for T = 10 on the numpy expectation and on
  the compiled one, side by side (their ratio);
* ``optimal-dp-penalty-T10``: ``solve(10, PENALTY_GRID, penalty=True)``, the loss with an input penalty
  (the 3-D tables, 40 gamma nodes; no target: its cost is stated beside the 2-D rows); T = 30 and
  T = 100 (``optimal-dp-penalty-T30``, ``-T100``: 76 s and more than 285 s of wall time on two quiet cores,
  measured) only when asked,
  ``--penalty-horizons 30 100`` (:func:`penalty_cases`);
* ``ext-optimal-integrator``: the whole study (default parameters, the sweeps on the ``processes``
  executor, one worker per core), target <= 10 minutes on 2 cores.

Quick mode (``dualopt bench --quick``, a smoke test) times the T = 3 solve on both engines only.

Run alone: ``python benchmarks/optimal.py [--quick] [--out DIR]``; ``--out`` also writes the timed study's
``ext-optimal-integrator.json`` and figure into DIR (the same run gives the tables and the timing).
``--penalty-horizons T ...`` times only the penalised solves for those T; ``--penalty-refinement T`` prints the
penalised optimal loss on PENALTY_GRID and on its (eta, beta) nodes refined 2x (:func:`penalty_refinement`,
a measurement of accuracy, not of time).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

try:
    from dualopt.bench import CaseResult, children_cpu, timed
except ImportError:  # pragma: no cover - run as a script outside the package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dualopt.bench import CaseResult, children_cpu, timed

from dualopt import optimal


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
    out += penalty_cases(log, (10,), t10=sc)
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    c0, k0 = time.process_time(), children_cpu()
    # the target is for 2 cores: the sweeps' chunks on a process per core (the results do not depend on it)
    st, outcome = timed(lambda: EXPERIMENTS["ext-optimal-integrator"].run(executor="processes"))
    out.append(CaseResult("ext-optimal-integrator", int(outcome.params["runs"]), 100, st, st, "s/study",
                          target="<= 600 s", met=st <= 600.0,
                          notes={"verdict": outcome.verdict.status, "seconds": outcome.data.get("seconds"),
                                 "cpu_s": time.process_time() - c0, "workers_cpu_s": children_cpu() - k0,
                                 "load_average": list(os.getloadavg())}))
    log(f"  study: {st:.1f} s (target <= 600 s)")
    if save is not None:
        from dualopt.experiments.base import write_outcome

        log(f"  wrote {', '.join(str(p) for p in write_outcome(outcome, save))}")
    return out


def penalty_cases(log, horizons=(10,), t10: float | None = None) -> list:
    """``optimal-dp-penalty-T{T}`` rows: ``solve(T, PENALTY_GRID, penalty=True)`` for each T, wall and CPU time.

    ``t10``: the 2-D T = 10 solve's seconds, the T = 10 row's reference (its ratio); the cost per stage is
    the same at every stage, so the other rows are stated per grid point and stage.
    """
    pgrid, out = optimal.PENALTY_GRID, []
    ppoints = _points(pgrid) * pgrid.n_gamma
    unit = "us/grid-point-stage"
    engine = "compiled" if optimal._compiled_loop() is not None else "numpy"
    for T in horizons:
        c0 = time.process_time()
        sp, solp = timed(lambda: optimal.solve(T, pgrid, penalty=True))
        cpu = time.process_time() - c0
        ref = {"reference": "optimal-dp-T10", "ratio": sp / t10} if T == 10 and t10 else {}
        out.append(CaseResult(f"optimal-dp-penalty-T{T}", ppoints, T, sp, sp / (T * ppoints) * 1e6, unit, **ref,
                              notes={"grid": optimal.grid_config(pgrid), "edge_hits": int(solp.edge_hits.sum()),
                                     "engine": engine, "cpu_s": cpu, "threads": solp._table.threads,
                                     "load_average": list(os.getloadavg())}))
        log(f"  DP with input penalty T={T}: {sp:.2f} s wall, {cpu:.2f} s CPU, load {os.getloadavg()[0]:.1f}")
    return out


#: priors and penalties of :func:`penalty_refinement` (P(0) = 1, so b_hat(0) = beta0)
REFINE_BETA0 = (0.25, 0.5, 1.0, 2.0, 4.0)
REFINE_RHO = (0.01, 0.1, 1.0, 10.0)


def penalty_refinement(T: int, log=print) -> dict:
    """The penalised optimal loss from every (beta0, rho) of REFINE_BETA0 x REFINE_RHO on PENALTY_GRID and on
    the same grid with its (eta, beta) nodes refined 2x (81 x 61, the gamma axis kept), and the largest
    relative change (the refinement error in (eta, beta); the gamma axis's is measured apart, docs)."""
    import dataclasses

    coarse = optimal.PENALTY_GRID
    fine = dataclasses.replace(coarse, n_eta=(coarse.n_eta - 1) * 2 + 1, n_beta=(coarse.n_beta - 1) * 2 + 1)
    losses = {}
    for name, grid in (("PENALTY_GRID", coarse), ("eta-beta x2", fine)):
        c0, w0 = time.process_time(), time.perf_counter()
        sol = optimal.solve(T, grid, penalty=True)
        losses[name] = {(b, rho): sol.optimal_loss(b, 0.0, float(optimal.gamma_of(rho, b, 1.0)))
                        for b in REFINE_BETA0 for rho in REFINE_RHO}
        log(f"  T={T} {name} ({grid.n_eta} x {grid.n_beta} x {grid.n_gamma}): {time.perf_counter() - w0:.1f} s wall, "
            f"{time.process_time() - c0:.1f} s CPU, load {os.getloadavg()[0]:.1f}")
    change = {k: losses["eta-beta x2"][k] / losses["PENALTY_GRID"][k] - 1.0 for k in losses["PENALTY_GRID"]}
    worst = max(change, key=lambda k: abs(change[k]))
    for (b, rho), c in sorted(change.items()):
        log(f"    beta0={b:g} rho={rho:g}: {losses['PENALTY_GRID'][(b, rho)]:.5f} -> "
            f"{losses['eta-beta x2'][(b, rho)]:.5f} ({100 * c:+.3f} %)")
    log(f"  largest change {100 * change[worst]:+.3f} % at beta0={worst[0]:g}, rho={worst[1]:g}")
    return {"T": T, "losses": losses, "change": change, "worst": worst}


if __name__ == "__main__":  # pragma: no cover
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None, help="folder for the study's JSON and figure")
    ap.add_argument("--penalty-horizons", type=int, nargs="+", default=None,
                    help="time only the penalised solves for these horizons")
    ap.add_argument("--penalty-refinement", type=int, default=None, metavar="T",
                    help="only the penalised optimal loss on PENALTY_GRID and on its (eta, beta) nodes refined 2x")
    a = ap.parse_args()
    if a.penalty_refinement is not None:
        penalty_refinement(a.penalty_refinement)
    elif a.penalty_horizons:
        optimal.solve(2, optimal.PENALTY_GRID, penalty=True)  # the compile, before timing
        for row in penalty_cases(print, a.penalty_horizons):
            print(row)
    else:
        for row in cases(print, quick=a.quick, out=a.out):
            print(row)
