"""dual-horizon: batched Newton vs IPOPT, speed and agreement (issue 14), on the same problems.

Problems are taken from closed loops of ``dual-horizon`` itself (Newton, the
plant's estimator and reference, reference preview, theta_hat(0) perturbed
per run so the states differ): every ``every``-th step the controller's
:class:`~dualopt.controllers.horizon.HorizonProblem` is kept, with its three
starts (shifted previous plan, recursive one-step plan, zero). Both solvers
get exactly these starts.

Two uses:

* ``dualopt bench`` calls :func:`cases` (hooked into ``benchmarks/cases.py``):
  ``horizon-newton-compile`` (seconds to build the compiled solver: a numba
  compile, or a load from its disk cache), ``horizon-newton-compiled`` (the
  R problems of one step, compiled engine, one run after another),
  ``horizon-newton-batch`` (numpy engine, all R problems in one batched
  solve), ``horizon-newton-single`` (compiled, one problem per call) and their
  reference ``horizon-ipopt-per-run`` (casadi/IPOPT from every start, one
  problem at a time, the ``solver="ipopt"`` path), medians in us per
  run-step, at R = 200, N = 5 on (5.19) (least squares: P propagated) and
  (3.37) (projection). Target >= 100x. Then (not ``--quick``) ``horizon-montecarlo-study``: the
  Monte Carlo study of docs/extensions.md with its horizon variants, timed (:func:`study`; target
  <= 180 s on 2 cores).
* ``python benchmarks/horizon.py --study DIR``: that study alone, its tables and its timing
  (``DIR/horizon_study.json``, or ``--out``) in DIR.
* ``python benchmarks/horizon.py --problems 10000 --out horizon_agreement.json``:
  the agreement study: over (3.37), (5.19), (6.36) and N in {2, 5, 10}, Newton's
  V_N against IPOPT's best of the same starts; every problem where IPOPT is
  lower by more than 1e-9 (relative) is listed with its data.
* ``python benchmarks/horizon.py --store DIR`` samples the study's problems once
  and stores them with IPOPT's best-of-starts cost (one ``<plant>-N<N>.npz`` per
  plant and horizon; the IPOPT side, minutes of CPU, is paid once), and
  ``python benchmarks/horizon.py --check DIR`` solves the stored problems with
  this tree's Newton solver and compares (seconds; ``DIR/horizon_check.json``): the agreement check of a
  solver change on a fixed sample. The problems are those the storing tree's
  closed loops visited; the study above samples with the solver under test.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

try:
    from dualopt.bench import CaseResult, children_cpu, timed
except ImportError:  # pragma: no cover - run as a script outside the package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dualopt.bench import CaseResult, children_cpu, timed

from dualopt import horizon_newton as hn
from dualopt.atomic import check_output, write_json
from dualopt.controllers.horizon import DualHorizon, get_nlp
from dualopt.errors import ConfigError
from dualopt.experiments.extensions import (MC_SWEEP_FILES, PLANT_ESTIMATOR, PLANT_REFERENCE, montecarlo_sweeps,
                                            run_montecarlo)
from dualopt.simulate import RunConfig, simulate

AGREE_RTOL = 1e-9
PLANTS = ("eq3.37", "eq5.19", "eq6.36")
HORIZONS = (2, 5, 10)


def sample_problems(plant: str, N: int, runs: int, steps: int, every: int, seed: int = 0) -> list:
    """``HorizonProblem`` of every ``every``-th step of ``runs`` closed-loop runs (k >= every)."""
    est = PLANT_ESTIMATOR[plant]
    ref = PLANT_REFERENCE[plant]
    ctrl = DualHorizon(horizon=N, preview=ref)
    kept = []

    class Keep:
        name, requires_P = "keep", False

        def reset(self, R, n, m):
            ctrl.reset(R, n, m)

        def control(self, ctx):
            out = ctrl.control(ctx)
            if ctx.k % every == 0:
                kept.append(ctrl.last_problem)
            return out

        def config(self):
            return {}

    plant_o, est_o, _, kw = RunConfig(plant=plant, estimator=est, controller="dual-horizon", reference=ref,
                                      steps=steps, runs=runs).build()
    rng = np.random.default_rng(seed)
    kw["theta0"] = np.asarray(kw["theta0"], float) + rng.normal(scale=0.3, size=(runs, np.size(kw["theta0"])))
    with np.errstate(all="ignore"):
        simulate(plant_o, est_o, Keep(), **kw)
    return kept


def ipopt_best(prob, r: int) -> tuple[float, np.ndarray]:
    """IPOPT from every start of the problem's run r; the lowest converged (or start) cost."""
    nlp = get_nlp(prob.N, prob.kind, prob.n, prob.m, cost=prob.cost)
    d = prob.data
    par = nlp.params(d.theta[r:r + 1], d.z[r:r + 1], d.y_ref[r:r + 1], d.alpha[r:r + 1], d.lam[r:r + 1],
                     None if d.P is None else d.P[r:r + 1])[:, 0]
    lb, ub = (-np.inf, np.inf) if prob.u_max is None else (-prob.u_max, prob.u_max)
    best, best_u = np.inf, None
    for U0 in prob.starts.values():
        x, f, _status, _ = nlp.solve(U0[r], par, lb, ub)
        if x is not None and np.isfinite(f) and f < best:
            best, best_u = f, x
    return best, best_u


def _newton(prob, rows=None, engine="numpy"):
    d = prob.data if rows is None else prob.data.rows(rows)
    starts = [U0 if rows is None else U0[rows] for U0 in prob.starts.values()]
    return hn.solve_plan(d, starts, prob.u_max, engine=engine)


def compile_seconds() -> dict:
    """Seconds to build the compiled Newton solver in this process (a disk-cache load or a compile)."""
    from dualopt import horizon_kernel as hk
    from dualopt.horizon_model import HorizonData

    t0 = time.perf_counter()
    hk.kernels()
    rng = np.random.default_rng(0)
    for P in (np.eye(4)[None], None):  # least squares and projection: one version of each function
        d = HorizonData(rng.normal(size=(1, 4)), rng.normal(size=(1, 3)), np.ones((1, 2)), 0.1, 1.0, P, 2, 2)
        hn.solve_plan(d, [np.zeros((1, 2))], engine="compiled")
    return {"seconds": time.perf_counter() - t0, "folder": hk._cache_folder()}


def speed(plant: str, N: int, R: int, repeat: int = 3, n_ipopt: int | None = None, k: int = 30,
          chunks: int = 10) -> dict:
    """Per run-step times (medians) of Newton (numpy batch, compiled, compiled one problem per call) and IPOPT
    per run, on the R problems of step k; the two engines' costs compared. Wall clock (``*_us``) and CPU time
    (``*_cpu_us``, ``ratio_compiled_cpu``) of the compiled Newton solve and of IPOPT.

    The compiled Newton solve and IPOPT are timed **interleaved**: the problems IPOPT solves are cut into
    ``chunks`` slices, and each slice is solved by the compiled Newton (median of ``repeat`` calls, at least 3)
    and then by IPOPT, so that the two sides see the same moments of a shared machine. ``ratio_interleaved``
    is IPOPT's time over the compiled Newton's, both summed over the slices (the same problems), the verdict's
    number; ``ratio_interleaved_range`` the least and largest slice's ratio (the problems' spread, not only the
    machine's); ``ratio_compiled`` (all R problems in one call against IPOPT's mean) is kept beside it. IPOPT
    is timed once per problem (a second solve of the same problem would not be cheaper: it builds nothing per
    problem)."""
    probs = sample_problems(plant, N, R, k + 1, k)
    prob = probs[-1]
    t_b, res = timed(lambda: _newton(prob), repeat=repeat, warmup=1)  # numpy engine
    t_c, res_c = timed(lambda: _newton(prob, engine="compiled"), repeat=max(repeat, 5), warmup=1)
    c_c, _ = timed(lambda: _newton(prob, engine="compiled"), repeat=max(repeat, 5), warmup=1, clock=time.process_time)
    n_single = min(R, n_ipopt or R)
    t0 = time.perf_counter()
    for r in range(n_single):
        _newton(prob, np.array([r]), engine="compiled")
    t_s = (time.perf_counter() - t0) / n_single
    n_ip = min(R, n_ipopt or R)
    ipopt_best(prob, 0)  # builds the casadi model (cached), not timed
    worse, t_ip_sum, c_ip_sum, t_n_sum, ratios = 0, 0.0, 0.0, 0.0, []
    for rows in np.array_split(np.arange(n_ip), min(chunks, n_ip)):
        d_rows, starts_rows = prob.data.rows(rows), [U0[rows] for U0 in prob.starts.values()]  # (not timed)
        t_n, _ = timed(lambda: hn.solve_plan(d_rows, starts_rows, prob.u_max, engine="compiled"),
                       repeat=max(repeat, 3), warmup=1)
        t0, c0 = time.perf_counter(), time.process_time()
        for r in rows:
            best, _ = ipopt_best(prob, int(r))
            worse += int(res.V[r] > best + AGREE_RTOL * max(1.0, abs(best)))
        t_slice = time.perf_counter() - t0
        t_ip_sum, c_ip_sum, t_n_sum = t_ip_sum + t_slice, c_ip_sum + time.process_time() - c0, t_n_sum + t_n
        ratios.append(t_slice / t_n)
    t_i, c_i = t_ip_sum / n_ip, c_ip_sum / n_ip  # IPOPT per problem
    return {"plant": plant, "N": N, "R": R, "newton_batch_us": t_b / R * 1e6, "newton_compiled_us": t_c / R * 1e6,
            "newton_single_us": t_s * 1e6, "ipopt_us": t_i * 1e6, "ratio_batch": t_i / (t_b / R),
            "ratio_compiled": t_i / (t_c / R), "ratio_single": t_i / t_s,
            "ratio_interleaved": t_ip_sum / t_n_sum, "ratio_interleaved_range": [min(ratios), max(ratios)],
            "interleaved_chunks": len(ratios),
            "newton_compiled_cpu_us": c_c / R * 1e6, "ipopt_cpu_us": c_i * 1e6, "ratio_compiled_cpu": c_i / (c_c / R),
            "engines_max_dV": float(np.max(np.abs(res_c.V - res.V) / (1.0 + np.abs(res.V)))),
            "ipopt_lower": worse, "compared": n_ip, "newton_iterations_mean": float(res.iterations.mean()),
            "newton_status": {hn.STATUS[k]: int(v) for k, v in zip(*np.unique(res.status, return_counts=True))}}


def cases(log, quick: bool = False) -> list:
    """Bench rows: R = 200 (quick: 10), N = 5, on (5.19) and (3.37); the compiled solver's build time first;
    then (not quick) the Monte Carlo study's time (:func:`study`)."""
    R = 10 if quick else 200
    build = compile_seconds()
    log(f"  compiled Newton solver built in {build['seconds']:.2f} s (disk cache {build['folder'] or 'off'}: "
        "a compile on the first use of a build, a cache load after)")
    out = [CaseResult("horizon-newton-compile", 1, 1, build["seconds"], build["seconds"] * 1e6, unit="us per build",
                      notes={"cache_folder": build["folder"]})]
    for plant in ("eq5.19", "eq3.37"):
        m = speed(plant, 5, R, repeat=1, k=10, chunks=2) if quick else speed(plant, 5, R)
        log(f"  {plant} N=5 R={R}: Newton compiled {m['newton_compiled_us']:.0f} us, numpy batch "
            f"{m['newton_batch_us']:.0f} us, compiled one at a time {m['newton_single_us']:.0f} us, IPOPT "
            f"{m['ipopt_us']:.0f} us per run-step (x{m['ratio_compiled']:.1f} / x{m['ratio_batch']:.1f} / "
            f"x{m['ratio_single']:.1f}); CPU time: Newton compiled {m['newton_compiled_cpu_us']:.0f} us, IPOPT "
            f"{m['ipopt_cpu_us']:.0f} us (x{m['ratio_compiled_cpu']:.1f}); engines agree to {m['engines_max_dV']:.1e}; "
            f"interleaved with IPOPT, {m['interleaved_chunks']} slices: x{m['ratio_interleaved']:.1f} (slices "
            f"x{m['ratio_interleaved_range'][0]:.1f} to x{m['ratio_interleaved_range'][1]:.1f})")
        ref = f"horizon-ipopt-per-run-{plant}"
        notes = {k: m[k] for k in ("ipopt_lower", "compared", "newton_iterations_mean", "newton_status",
                                   "engines_max_dV", "newton_compiled_cpu_us", "ipopt_cpu_us", "ratio_compiled_cpu",
                                   "ratio_compiled", "ratio_interleaved_range", "interleaved_chunks")}
        notes["ratio_is"] = "IPOPT's time / the compiled Newton's on the same problems, slice by slice interleaved"
        out += [
            CaseResult(f"horizon-newton-compiled-{plant}", R, 1, m["newton_compiled_us"] * R * 1e-6,
                       m["newton_compiled_us"], reference=ref, ratio=m["ratio_interleaved"], target=">= 100x",
                       met=m["ratio_interleaved"] >= 100, notes=notes),
            CaseResult(f"horizon-newton-batch-{plant}", R, 1, m["newton_batch_us"] * R * 1e-6, m["newton_batch_us"],
                       reference=ref, ratio=m["ratio_batch"]),
            CaseResult(f"horizon-newton-single-{plant}", R, 1, m["newton_single_us"] * R * 1e-6,
                       m["newton_single_us"], reference=ref, ratio=m["ratio_single"]),
            CaseResult(ref, R, 1, m["ipopt_us"] * R * 1e-6, m["ipopt_us"]),
        ]
    if not quick:  # the Monte Carlo study with its horizon variants (minutes): issue 14's time target
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            st = study(tmp, log=log)
        runs = sum(r["runs"] for r in st["files"])
        out.append(CaseResult("horizon-montecarlo-study", runs, 400, st["wall_s"], st["wall_s"], "s/study",
                              target="<= 180 s on 2 cores", met=st["wall_s"] <= 180.0, notes=st))
    return out


def _study_problems(plant: str, N: int, per: int, seed: int, runs: int = 40):
    """The agreement study's problems of one plant and horizon, in its order: ``(prob, res, r)`` for every kept
    run r of a sampled step (finite theta_hat and a finite Newton cost), at most ``per``; ``res`` is the Newton
    result (engine "auto") of the whole step and the time it took, ``(res, seconds)``; ``runs`` closed-loop runs."""
    every = 5
    steps = every * int(np.ceil(per / runs)) + every
    count = 0
    for prob in sample_problems(plant, N, runs, steps, every, seed):
        tn = time.perf_counter()
        res = _newton(prob, engine="auto")
        timed_res = (res, time.perf_counter() - tn)
        for r in range(prob.data.R):
            if count >= per:
                return
            if np.all(np.isfinite(prob.data.theta[r])) and np.isfinite(res.V[r]):
                count += 1
                yield prob, timed_res, r


def _above(V, V_ref):
    """Whether the cost ``V`` is above ``V_ref`` by more than AGREE_RTOL (relative, at least absolute), elementwise:
    the one rule of every comparison of this study (IPOPT lower than Newton, Newton worse than the stored solver)."""
    return np.asarray(V) > np.asarray(V_ref) + AGREE_RTOL * np.maximum(1.0, np.abs(V_ref))


def agreement(n_problems: int, seed: int = 0, log=print) -> dict:
    """Newton vs IPOPT best-of-starts on about ``n_problems`` problems over PLANTS x HORIZONS."""
    per = int(np.ceil(n_problems / (len(PLANTS) * len(HORIZONS))))
    rows, lower = [], []
    for plant in PLANTS:
        for N in HORIZONS:
            t0 = time.perf_counter()
            count = 0
            t_newton = t_ipopt = 0.0
            last = None
            for prob, (res, dt), r in _study_problems(plant, N, per, seed):
                if res is not last:
                    t_newton += dt
                    last = res
                ti = time.perf_counter()
                best, u_ip = ipopt_best(prob, r)
                t_ipopt += time.perf_counter() - ti
                count += 1
                if _above(res.V[r], best):
                    lower.append({"plant": plant, "N": N, "k": prob.k, "run": r, "V_newton": float(res.V[r]),
                                  "V_ipopt": float(best), "U_newton": res.U[r].tolist(), "U_ipopt": u_ip.tolist(),
                                  "status": hn.STATUS[res.status[r]],
                                  "problem": DualHorizon._problem_dict(prob.data, r)})
            row = {"plant": plant, "N": N, "problems": count, "ipopt_lower": sum(
                1 for x in lower if x["plant"] == plant and x["N"] == N), "seconds": time.perf_counter() - t0,
                "newton_s": t_newton, "ipopt_s": t_ipopt}
            rows.append(row)
            log(json.dumps(row))
    return {"rtol": AGREE_RTOL, "rows": rows, "total": sum(r["problems"] for r in rows),
            "ipopt_lower_total": len(lower), "ipopt_lower": lower}


def store(out_dir, n_problems: int = 10_000, seed: int = 0, plants=PLANTS, horizons=HORIZONS, runs: int = 40,
          log=print) -> list:
    """Sample the agreement study's problems and store them with IPOPT's best-of-starts cost.

    One ``<plant>-N<N>.npz`` per plant and horizon in ``out_dir`` (written atomically): the problem data
    (``theta``, ``z``, ``y_ref``, ``alpha``, ``lam``, ``P`` (empty for the projection term), ``n``, ``m``, ``cost``),
    the starts ``(S, R, N)`` with their names, ``u_max`` (NaN: none), ``V_ipopt`` / ``U_ipopt`` (IPOPT from every
    start, the lowest) and ``V_newton`` (the storing tree's solver). ``runs``: closed-loop runs sampled (the
    study's 40). Returns the paths.
    """
    from dualopt.atomic import atomic_open

    per = int(np.ceil(n_problems / (len(PLANTS) * len(HORIZONS))))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for plant in plants:
        for N in horizons:
            keep = []
            t0 = time.process_time()
            for prob, (res, _dt), r in _study_problems(plant, N, per, seed, runs):
                best, u_ip = ipopt_best(prob, r)
                keep.append((prob, r, best, np.full(N, np.nan) if u_ip is None else np.asarray(u_ip, float),
                             float(res.V[r])))
            d0 = keep[0][0].data
            data = {f: np.stack([getattr(p.data, f)[r] for p, r, *_ in keep]) for f in ("theta", "z", "y_ref", "alpha",
                                                                                       "lam")}
            data["P"] = np.stack([p.data.P[r] for p, r, *_ in keep]) if d0.P is not None else np.zeros((0,))
            names = list(keep[0][0].starts)
            starts = np.stack([np.stack([p.starts[s][r] for p, r, *_ in keep]) for s in names])
            u_max = keep[0][0].u_max
            path = out / f"{plant}-N{N}.npz"
            with atomic_open(path, "wb") as fh:
                np.savez(fh, **data, n=d0.n, m=d0.m, cost=d0.cost, starts=starts, start_names=np.array(names),
                         u_max=np.nan if u_max is None else float(u_max), V_ipopt=np.array([k[2] for k in keep]),
                         U_ipopt=np.stack([k[3] for k in keep]), V_newton=np.array([k[4] for k in keep]))
            paths.append(path)
            log(json.dumps({"plant": plant, "N": N, "problems": len(keep), "cpu_s": time.process_time() - t0,
                            "file": path.name}))
    return paths


def check(store_dir, engine: str = "auto", log=print) -> dict:
    """This tree's Newton solver on the problems of :func:`store` against the stored IPOPT costs.

    Per file: problems, ``ipopt_lower`` (IPOPT lower by more than AGREE_RTOL), ``vs_stored_worse`` /
    ``vs_stored_better`` (Newton's cost above / below the storing solver's by more than AGREE_RTOL, relative),
    iterations, status counts, CPU seconds of the solve.
    """
    from dualopt.horizon_model import HorizonData

    rows, lower = [], []
    for path in sorted(Path(store_dir).glob("*-N*.npz")):
        f = np.load(path)
        P = f["P"] if f["P"].size else None
        d = HorizonData(f["theta"], f["z"], f["y_ref"], f["alpha"], f["lam"], P, int(f["n"]), int(f["m"]),
                        str(f["cost"]))
        u_max = None if np.isnan(f["u_max"]) else float(f["u_max"])
        c0 = time.process_time()
        res = hn.solve_plan(d, list(f["starts"]), u_max, engine=engine)
        cpu = time.process_time() - c0
        Vi, Vs = f["V_ipopt"], f["V_newton"]
        low = np.flatnonzero(_above(res.V, Vi)).tolist()
        lower += [{"file": path.name, "index": i, "V_newton": float(res.V[i]), "V_ipopt": float(Vi[i]),
                   "U_newton": res.U[i].tolist(), "U_ipopt": f["U_ipopt"][i].tolist()} for i in low]
        row = {"file": path.name, "problems": d.R, "ipopt_lower": len(low),
               "vs_stored_worse": int(np.sum(_above(res.V, Vs))), "vs_stored_better": int(np.sum(_above(Vs, res.V))),
               "newton_iterations_mean": float(res.iterations.mean()), "cpu_s": cpu,
               "status": {hn.STATUS[k]: int(v) for k, v in zip(*np.unique(res.status, return_counts=True))}}
        rows.append(row)
        log(json.dumps(row))
    return {"rtol": AGREE_RTOL, "rows": rows, "total": sum(r["problems"] for r in rows),
            "ipopt_lower_total": len(lower), "ipopt_lower": lower}


#: The Monte Carlo study of docs/extensions.md with its horizon variants (issue 14's time target): the
#: horizon-variant files (dual-horizon N = 1, 2, 5, 10; (5.19) also the expected cost N = 2, 5, 10), then the
#: 7200-run study files. One stream of chunks on one pool, the dearest sweeps first: the short chunks of the
#: 7200 runs (compiled engine) fill the pool while the last horizon chunks finish.
STUDY_FILES = ("examples/montecarlo_horizon_eq5.19.toml", "examples/montecarlo_horizon_eq3.37.toml") + MC_SWEEP_FILES


def study(out_dir, workers: int = 2, files=STUDY_FILES, log=print) -> dict:
    """Time the Monte Carlo study: every file's sweep by one :func:`run_montecarlo` call on the ``processes``
    executor (``workers`` processes, one pool for all of them) into ``out_dir/<file stem>/<plant>``.

    ``out_dir`` must be empty or absent: a finished chunk found there is reused, not run, and the time
    would not be the study's. Returns ``{"files": [{file, runs, done_s, lost_chunks}], "wall_s", "cpu_s",
    "cpu_parent_s", "cpu_workers_s", "workers", "load_before", "load_after"}`` (``done_s``: from the start
    until that file's table was written; CPU: user + system of this process and of the finished worker
    processes).
    """
    import os

    from dualopt.errors import ConfigError

    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise ConfigError("--study", f"{out} is not empty: a study's time needs a fresh folder (finished chunks "
                          "found there are reused, not run)")
    sweeps, source = {}, {}
    for name in files:
        for plant, doc in montecarlo_sweeps([name]).items():
            key = f"{Path(name).stem}/{plant}"
            sweeps[key], source[key] = doc, name
    load0 = os.getloadavg()[0]
    c0, k0, t0 = time.process_time(), children_cpu(), time.perf_counter()
    table = run_montecarlo(sweeps, out, executor="processes", workers=workers)
    wall = time.perf_counter() - t0
    cpu_parent, cpu_workers = time.process_time() - c0, children_cpu() - k0
    load1 = os.getloadavg()[0]
    rows = []
    for key, done in table.attrs["sweeps"].items():
        row = {"file": source[key], "runs": done["runs"], "done_s": done["seconds"],
               "lost_chunks": sum(1 for f in table.attrs["failed"] if f[0] == key)}
        rows.append(row)
        log(f"  {row['file']}: {row['runs']} runs, its table written at {row['done_s']:.1f} s")
    cpu = cpu_parent + cpu_workers
    log(f"  the study: {len(table)} runs, {wall:.1f} s wall, CPU {cpu_workers:.1f} s in the workers + "
        f"{cpu_parent:.1f} s, {workers} workers, load {load0:.2f} -> {load1:.2f} (target <= 180 s on 2 cores)")
    return {"files": rows, "wall_s": wall, "cpu_s": cpu, "cpu_parent_s": cpu_parent, "cpu_workers_s": cpu_workers,
            "workers": workers, "load_before": load0, "load_after": load1}


def default_out(a) -> Path:
    """Where a mode writes its JSON when ``--out`` is not given: a study's and a check's into their folder (the
    study's own timing beside its tables), the speed rows and the agreement study here."""
    if a.study:
        return Path(a.study) / "horizon_study.json"
    if a.check:
        return Path(a.check) / "horizon_check.json"
    return Path("horizon_speed.json" if a.speed else "horizon_agreement.json")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problems", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None,
                    help="the result JSON (default: DIR/horizon_study.json with --study, DIR/horizon_check.json with "
                         "--check, else horizon_speed.json or horizon_agreement.json here)")
    ap.add_argument("--speed", action="store_true", help="only the speed rows (R = 200, N = 2, 5, 10)")
    ap.add_argument("--n-ipopt", type=int, default=None, help="--speed: IPOPT on the first K problems only")
    ap.add_argument("--store", metavar="DIR", help="sample the study's problems, store them with IPOPT's costs")
    ap.add_argument("--check", metavar="DIR", help="this tree's Newton on the problems --store wrote")
    ap.add_argument("--study", metavar="DIR", help="time the Monte Carlo study and its horizon variants into DIR "
                    "(fresh; the tables are written there), 2 worker processes")
    a = ap.parse_args(argv)
    if a.store:
        store(a.store, a.problems, a.seed)
        return 0
    out = a.out or default_out(a)
    try:  # before the work (minutes of it): a study's folder it makes, otherwise the file's
        if a.study and not a.out:
            check_output(a.study, "--study", folder=True)
        else:
            check_output(out, "--out")
    except ConfigError as e:
        print(f"horizon.py: error: {e}", file=sys.stderr)
        return 2
    if a.study:
        doc = study(a.study)
    elif a.check:
        doc = check(a.check)
    elif a.speed:
        doc = {"compile": compile_seconds(),
               "speed": [speed(pl, N, 200, n_ipopt=a.n_ipopt) for pl in ("eq5.19", "eq3.37") for N in (2, 5, 10)]}
    else:
        doc = agreement(a.problems, a.seed)
    write_json(out, doc, indent=1)  # atomic: a killed run never leaves half a file
    print(json.dumps({k: v for k, v in doc.items() if k != "ipopt_lower"}, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
