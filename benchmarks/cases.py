"""Benchmark cases of issue 8, run by ``dualopt bench`` (or ``python benchmarks/cases.py``).

A plain script rather than pytest-benchmark or asv, because every target of
the issue is a *ratio* of two measurements taken side by side in the same
process (batched vs single run, batched solve vs IPOPT), on a shared two-core
machine where absolute times drift between processes; a plain script times
the reference and the case back to back and writes one JSON document with
both. pytest-benchmark compares a case with its own earlier saved runs (not
with another case measured now) and would make a timing a test; the suite
only smoke-tests ``dualopt bench --quick``.

Cases
-----
closed-loop-batch
    ``dual-projection`` on (3.37) (projection estimator, alpha = 0.1,
    lam = 1, square wave), R runs x N steps through ``simulate`` with every
    series recorded; reference: ``closed-loop-single``. Target <= 0.5 us per
    run-step.
closed-loop-batch-metrics
    The same with only the series the metrics need (``record=``), which is
    what a sweep uses; shows what writing the full output costs.
closed-loop-single
    One run of N steps through the public API ``run_config``; target
    <= 10 us per step.
engine-overhead
    The certainty-equivalence ``str`` law (a one-line closed form) in the same
    batch: the engine's own cost per run-step, without a dual solve.
dual-solve-batch
    The per-step dual problem (3.20)-(3.22) of R runs, taken from the closed
    loop (``StepProblem`` of the last step, diverse through random theta0 and
    noise), solved by ``StepProblem.solve`` (quintic bracket of Lemma 1,
    Chandrupatla); reference ``ipopt-per-problem``: casadi ``nlpsol('ipopt')``
    on V(u) (the cross-check layer's builder), one solve per problem from
    u_c; target >= 1000x faster per problem.
batch-equals-single
    Not a timing: the largest difference between the batched trajectories and
    the single runs with the same seeds (target <= 1e-12).
reproduce-defaults, reproduce-sensitivity
    ``dualopt reproduce --all`` in fresh processes (full suite only; added by
    :func:`dualopt.bench.reproduce_timings`, medians of three).
sweep-throughput
    ``run_sweep`` in process on a small alpha x lam x seed grid (runs/s).
closed-loop-batch-compiled, compiled-first-call, compiled-cache-load, cli-simulate-10^4-steps
    Only when numba is importable (optional extra ``dualopt[fast]``): the
    same batch (sweep recording) through ``simulate(..., engine="compiled")``
    with 1 thread and with every core (``$DUALOPT_THREADS``; batches under
    1024 runs per thread use fewer, the row says how many ran), the largest
    difference from the numpy engine, the first call in this process (compile
    or disk-cache load), the load alone in a fresh process with the cache warm,
    and the wall time of a whole ``dualopt simulate --steps 10000 --engine
    compiled`` command. Targets: <= 1 s load, <= 2 s for the command.
engine / hand-written anchor
    ``benchmarks/anchor.py``: the (3.37) + projection (3.13) + dual projection
    loop written by hand for that one case, on the same runs and thread counts;
    the two are checked to agree and the ratio is printed (target <= 1.3x).
single-run-compiled LAW
    One run of 10^4 steps of every law the compiled engine runs (target
    <= 5 us/step), and the list of laws that run on the numpy engine only.
    The engine builds a run's events when they are first read; the row's
    time leaves them unread, its notes give the time with them read.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:
    from dualopt.bench import CaseResult, timed
except ImportError:  # pragma: no cover - run as a script outside the package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dualopt.bench import CaseResult, timed
from dualopt.optimal import loop_config

PLANT = "eq3.37"
BASE = {"plant": PLANT, "controller": "dual-projection", "estimator": "projection", "alpha": 0.1, "lam": 1.0}

FULL = {"batch_runs": 10_000, "batch_steps": 1000, "single_steps": 1000, "solve_runs": 10_000, "ipopt_n": 200,
        "eq_runs": 8, "eq_steps": 300, "repeat": 2, "sweep": True}
QUICK = {"batch_runs": 1000, "batch_steps": 100, "single_steps": 300, "solve_runs": 2000, "ipopt_n": 25,
         "eq_runs": 4, "eq_steps": 80, "repeat": 1, "sweep": False}


def _random_theta0(R: int, seed: int = 7) -> np.ndarray:
    """Initial estimates around the catalogue's theta_hat(0) = 0.1 (b1_hat(0) kept positive)."""
    rng = np.random.default_rng(seed)
    th = 0.1 + rng.uniform(-0.5, 0.5, (R, 4))
    th[:, 2] = rng.uniform(0.05, 2.0, R)
    return th


def _batch(controller: str, R: int, N: int, record=None, extra=None):
    from dualopt.simulate import RunConfig, simulate

    cfg = dict(BASE, controller=controller, steps=N, runs=R, noise_std=0.02, seed=list(range(R)))
    if controller == "str":
        cfg.pop("lam")
    cfg.update(extra or {})
    rc = RunConfig.from_dict(cfg)
    plant, est, ctrl, kw = rc.build()
    kw["theta0"] = _random_theta0(R)

    def go():
        return simulate(plant, est, ctrl, **kw, record=record)

    return go, ctrl


def case_closed_loop(p, log):
    from dualopt.simulate import run_config

    R, N = p["batch_runs"], p["batch_steps"]
    out = []
    # single run through the public API (the reference of the batch)
    cfg = dict(BASE, steps=p["single_steps"])
    run_config(dict(cfg, steps=20))  # imports, generated modules, caches
    t_single, _ = timed(lambda: run_config(cfg), repeat=max(2, p["repeat"]))
    single_us = t_single / p["single_steps"] * 1e6
    log(f"  closed-loop-single: {single_us:.1f} us/step")
    single = CaseResult("closed-loop-single", 1, p["single_steps"], t_single, single_us, "us/step",
                        target="<= 10 us/step", met=single_us <= 10.0)

    warm, _ = _batch("dual-projection", R, 20)
    warm()  # warms the allocator (the first touch of fresh memory is slow on VMs)
    go, _ = _batch("dual-projection", R, N)
    t_b, res = timed(go, repeat=p["repeat"])
    del res
    b_us = t_b / (R * N) * 1e6
    log(f"  closed-loop-batch: {b_us:.3f} us/run-step")
    out.append(CaseResult("closed-loop-batch", R, N, t_b, b_us, reference="closed-loop-single",
                          ratio=single_us / b_us, target="<= 0.5 us/run-step", met=b_us <= 0.5,
                          notes={"record": "all series", "repeat": p["repeat"]}))
    go_m, _ = _batch("dual-projection", R, N, record=("y", "y_ref", "u", "theta_hat", "theta_true"))
    t_m, res = timed(go_m, repeat=p["repeat"])
    del res
    m_us = t_m / (R * N) * 1e6
    log(f"  closed-loop-batch-metrics: {m_us:.3f} us/run-step")
    out.append(CaseResult("closed-loop-batch-metrics", R, N, t_m, m_us, reference="closed-loop-single",
                          ratio=single_us / m_us, target="<= 0.5 us/run-step", met=m_us <= 0.5,
                          notes={"record": "y, y_ref, u, theta_hat, theta_true"}))
    go_s, _ = _batch("str", R, N, record=("y", "y_ref", "u", "theta_hat", "theta_true"))
    t_s, res = timed(go_s, repeat=p["repeat"])
    del res
    s_us = t_s / (R * N) * 1e6
    log(f"  engine-overhead (str): {s_us:.3f} us/run-step")
    out.append(CaseResult("engine-overhead", R, N, t_s, s_us, reference="closed-loop-batch-metrics",
                          ratio=m_us / s_us, notes={"controller": "str (closed form)", "record": "metrics"}))
    out.append(single)
    return out


def _ipopt_solver(prob):
    """casadi nlpsol('ipopt') on V(u): the cross-check layer's builder, or a minimal local one."""
    try:
        from dualopt.crosscheck_solvers import ipopt_solver

        S, _ = ipopt_solver(prob.cost_ref, prob.param_names)
        return S, "dualopt.crosscheck_solvers.ipopt_solver"
    except ImportError:  # pragma: no cover - before the cross-check layer exists
        import casadi as ca

        u = ca.SX.sym("u")
        p = ca.SX.sym("p", 5)  # b1, free_err, alpha, lam, M
        f = (p[0] * u + p[1]) ** 2 + p[2] * u**2 + p[3] / (p[4] + u**2)
        S = ca.nlpsol("bench_dual_projection", "ipopt", {"x": u, "p": p, "f": f},
                      {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12})
        return S, "benchmarks/cases.py minimal nlpsol"


def case_dual_solve(p, log):
    R = p["solve_runs"]
    go, ctrl = _batch("dual-projection", R, 40)
    go()
    prob = ctrl.get_last_problem()

    def solve():
        return prob.solve("chandrupatla", xtol=ctrl.xtol, rtol=ctrl.rtol, maxiter=ctrl.maxiter)

    solve()
    t_b, res = timed(solve, repeat=5)
    u_batch = res.root.copy()
    b_us = t_b / R * 1e6
    S, builder = _ipopt_solver(prob)
    P = np.stack([prob.params[n] for n in prob.param_names], axis=1)
    x0 = prob.bounds[0]
    n = min(p["ipopt_n"], R)
    rows = np.linspace(0, R - 1, n).astype(int)
    S(x0=float(x0[rows[0]]), p=P[rows[0]])  # first call builds the solver
    u_ip = np.empty(n)
    t = time.perf_counter()
    for i, r in enumerate(rows):
        u_ip[i] = float(S(x0=float(x0[r]), p=P[r])["x"])
    t_ip = time.perf_counter() - t
    ip_us = t_ip / n * 1e6
    ub = u_batch[rows]
    agree = np.abs(u_ip - ub) <= 1e-6 * (1 + np.abs(ub))
    # where they differ, which one has the lower cost?
    V_b = prob.subset(rows).V(ub)
    V_i = prob.subset(rows).V(u_ip)
    ip_lower = int(np.sum(~agree & (V_i < V_b - 1e-12 * (1 + np.abs(V_b)))))
    log(f"  dual-solve-batch: {b_us:.3f} us/problem; ipopt {ip_us:.0f} us/problem; agree {agree.mean():.3f}")
    ip = CaseResult("ipopt-per-problem", 1, 1, t_ip, ip_us, "us/problem",
                    notes={"problems": n, "builder": builder, "start": "u_c (first printed bound)",
                           "calls": "one nlpsol call per problem"})
    rows_out = [ip]
    batched = _ipopt_batched(prob, P[rows], x0[rows])
    if batched is not None:
        t_ipb, u_ipb, n_iter = batched
        ipb_us = t_ipb / n * 1e6
        agree_b = np.abs(u_ipb - ub) <= 1e-6 * (1 + np.abs(ub))
        log(f"  ipopt batched (one NLP of {n} problems): {ipb_us:.0f} us/problem; agree {agree_b.mean():.3f}")
        rows_out.append(CaseResult("ipopt-batched (one NLP for the batch)", n, 1, t_ipb, ipb_us, "us/problem",
                                   reference="ipopt-per-problem", ratio=ip_us / ipb_us,
                                   notes={"problems": n, "ipopt_iterations": n_iter,
                                          "agree_with_batch_solve": float(agree_b.mean()),
                                          "what": "sum of the n costs over n variables (a block-diagonal NLP), "
                                                  "one nlpsol call; same starts u_c; the ratio is the per-call "
                                                  "overhead of IPOPT that one-at-a-time pays n times"}))
        rows_out.append(CaseResult("dual-solve-batch vs ipopt-batched", R, 1, t_b, b_us, "us/problem",
                                   reference="ipopt-batched (one NLP for the batch)", ratio=ipb_us / b_us))
    return [CaseResult("dual-solve-batch", R, 1, t_b, b_us, "us/problem", reference="ipopt-per-problem",
                       ratio=ip_us / b_us, target=">= 1000x", met=ip_us / b_us >= 1000,
                       notes={"method": "chandrupatla", "mean_iterations": float(np.mean(res.iterations)),
                              "agree_with_ipopt": float(agree.mean()), "compared": n,
                              "ipopt_lower_cost_where_different": ip_lower,
                              "status_counts": {int(s): int(c) for s, c in
                                                zip(*np.unique(res.status, return_counts=True))}})] + rows_out


def _ipopt_batched(prob, P, x0):
    """One IPOPT solve of the n problems together: ``(seconds, u, iterations)``, or None without casadi.

    The NLP is min over u_1..u_n of sum_i V(u_i; p_i): the problems are independent, so its
    minimisers are theirs; this is IPOPT given the whole batch at once (its per-call set-up paid
    once), the fairest batched comparison with the batched solve.
    """
    try:
        import casadi as ca

        from dualopt.crosscheck_solvers import casadi_cost
    except ImportError:  # pragma: no cover - casadi is in the crosscheck extra
        return None
    n, q = P.shape
    u, p, f = casadi_cost(prob.cost_ref, q)
    V = ca.Function("V_one", [u, p], [f])
    U = ca.SX.sym("U", n)
    Pm = ca.SX.sym("P", q, n)
    total = ca.sum2(V.map(n)(U.T, Pm))
    S = ca.nlpsol("bench_batched", "ipopt", {"x": U, "p": ca.vec(Pm), "f": total},
                  {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12,
                   "ipopt.max_iter": 500})
    pv = np.asarray(P, float).reshape(-1)  # vec(Pm) stacks its columns: problem i's parameters in turn
    S(x0=x0, p=pv)  # first call builds the solver
    t = time.perf_counter()
    sol = S(x0=x0, p=pv)
    dt = time.perf_counter() - t
    return dt, np.asarray(sol["x"]).ravel(), int(S.stats().get("iter_count", -1))


def case_equality(p, log):
    from dualopt.simulate import RunConfig, run_config, simulate

    R, N = p["eq_runs"], p["eq_steps"]
    th = _random_theta0(R, seed=3)
    worst = 0.0
    for ctrl_name in ("dual-projection", "dual-ls"):
        est = "rls" if ctrl_name == "dual-ls" else "projection"
        cfg = dict(BASE, controller=ctrl_name, estimator=est, steps=N, noise_std=0.05)
        rc = RunConfig.from_dict(dict(cfg, runs=R, seed=list(range(100, 100 + R))))
        plant, e, c, kw = rc.build()
        kw["theta0"] = th
        batch = simulate(plant, e, c, **kw)
        for r in range(R):
            single = run_config(dict(cfg, theta0=th[r].tolist(), seed=100 + r)).run(0)
            b = batch.run(r)
            for key in ("y", "u", "theta_hat"):
                if b[key].shape != single[key].shape:
                    worst = float("inf")
                    continue
                worst = max(worst, float(np.max(np.abs(b[key] - single[key]), initial=0.0)))
    log(f"  batch-equals-single: max |batch - single| = {worst:.3g}")
    return [CaseResult("batch-equals-single", R, N, 0.0, worst, "max abs diff", target="<= 1e-12",
                       met=worst <= 1e-12, notes={"controllers": ["dual-projection", "dual-ls"],
                                                   "series": ["y", "u", "theta_hat"], "noise_std": 0.05})]


def case_sweep(p, log):
    from dualopt.sweep import parse_sweep, run_sweep

    doc = {"base": dict(BASE, steps=200, noise_std=0.05),
           "grid": {"alpha": [0.01, 0.03, 0.1, 0.3, 1.0], "lam": [0.1, 0.3, 1.0, 3.0], "seed": list(range(50))}}
    doc["base"].pop("alpha"), doc["base"].pop("lam")
    sw = parse_sweep(doc)
    with tempfile.TemporaryDirectory() as tmp:
        t, table = timed(lambda: run_sweep(sw, Path(tmp) / "s", progress=False, heatmap=False))
    per = t / (len(table) * 200) * 1e6
    log(f"  sweep-throughput: {len(table) / t:.0f} runs/s ({per:.3f} us/run-step)")
    return [CaseResult("sweep-throughput", len(table), 200, t, per, notes={"runs_per_second": len(table) / t,
                                                                           "chunk_size": sw.chunk_size})]


def _interleaved(fn_a, fn_b, repeat: int):
    """Median wall seconds of ``fn_a()`` and of ``fn_b()``, called alternately ``repeat`` times each (after
    one untimed call of each), so that both see the same load of a shared machine; then the two medians of
    this process's CPU seconds (all its threads)."""
    fn_a(), fn_b()
    times: dict = {"a": [], "b": [], "ca": [], "cb": []}
    for _ in range(repeat):
        for key, fn in (("a", fn_a), ("b", fn_b)):
            c, t = time.process_time(), time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t)
            times["c" + key].append(time.process_time() - c)
    return tuple(float(np.median(times[k])) for k in ("a", "b", "ca", "cb"))


def _with_threads(n: int, fn):
    """``fn()`` with the compiled batch split over ``n`` threads (``$DUALOPT_THREADS``)."""
    old = os.environ.get("DUALOPT_THREADS")
    os.environ["DUALOPT_THREADS"] = str(n)
    try:
        return fn()
    finally:
        if old is None:
            os.environ.pop("DUALOPT_THREADS", None)
        else:
            os.environ["DUALOPT_THREADS"] = old


#: one single-run configuration per law the compiled engine runs (the others: ``unsupported``)
LAW_CONFIGS = {
    "str": dict(BASE, controller="str", lam=None),
    "one-step-ahead": dict(BASE, controller="one-step-ahead", alpha=None, lam=None),
    "dual-projection": dict(BASE),
    "dual-ls": dict(BASE, controller="dual-ls", estimator="rls"),
    "cautious": dict(BASE, controller="cautious", estimator="rls", alpha=None, lam=None),
    "padilla": dict(BASE, controller="padilla", estimator="rls", alpha=None, lam=0.8),
    "goodwin": dict(BASE, controller="goodwin", estimator="rls"),
    "dual-taylor": dict(BASE, controller="dual-taylor"),
    "wittenmark": dict(BASE, controller="wittenmark", estimator="rls"),
    "dual-gain": dict(BASE, controller="dual-gain"),
    "dual-minmax": dict(BASE, controller="dual-minmax"),
    "model-reference": dict(BASE, controller="model-reference", alpha=None, lam=None),
    # chapter 6 on its plant (6.36), and the plant/model law of section 3.2 on (3.8), as in the experiments
    "pole-placement": dict(BASE, plant="eq6.36", controller="pole-placement", alpha=None, lam=None,
                           theta0=[1.0, -0.5, 0.1, 0.2]),
    "dual-pole-placement": dict(BASE, plant="eq6.36", controller="dual-pole-placement", alpha=1.0, lam=10.0,
                                theta0=[1.0, -0.5, 0.1, 0.2]),
    "dual-plant-model": dict(BASE, plant="eq3.8", controller="dual-plant-model", estimator="rls", lam=None,
                             P0=10000.0, theta0=[0.0, 0.0, 0.1, 0.0], y_init=[0.5, 0.5], u_init=[0.0]),
    # the yardstick's loop (ext-optimal-integrator, beta0 = 0.5), T = 50 tables
    "optimal-dual": dict(loop_config(0.5, 50), controller="optimal-dual", controller_options={"horizon": 50}, seed=0),
}
#: ``law -> (steps, runs, why)`` of its single-run row where one run of 10^4 steps cannot be: optimal-dual's
#: tables serve T steps (a T = 10^4 solve would take ~7 min); 200 runs of T = 50 steps in one call are 10^4
#: run-steps on one thread (the runs one after another, as the steps of one run)
LAW_SHAPES = {"optimal-dual": (50, 200, "runs of the tables' horizon T = 50 (a 10^4-step run needs a T = 10^4 "
                                        "solve), in one call on one thread: us per run-step")}


def case_compiled(p, log, batch_us, single_us):
    """The compiled engine next to the numpy cases, its thread count, cache load and the hand-written anchor."""
    from dualopt import compiled
    from dualopt.simulate import run_config

    if not compiled.available():
        log("  compiled: skipped (numba not installed; pip install 'dualopt[fast]')")
        return []
    t0 = time.perf_counter()
    first = run_config(dict(BASE, steps=20), engine="compiled")  # compiles or loads the kernel (once per process)
    t_first = time.perf_counter() - t0
    out = [CaseResult("compiled-first-call (this process)", 1, 20, t_first, t_first * 1e6, "us",
                      notes={"numba_cache": first.meta.get("numba_cache"),
                             "compile_or_load_s": first.meta.get("compile_or_load_s"),
                             "cache_dir": first.meta.get("numba_cache_dir")})]
    log(f"  compiled first call: {t_first:.2f} s ({first.meta.get('numba_cache')}, "
        f"loop {first.meta.get('compile_or_load_s')} s)")
    if p is QUICK:  # the smoke test of the suite: no subprocesses (the full run measures them)
        log("  fresh-process rows: full run only")
    else:
        out += _fresh_process_rows(p, log)
    return out + _compiled_rows(p, log, batch_us, single_us)


def _fresh_process_rows(p, log):
    """A fresh process with the cache warm: the loop load alone, and a whole CLI command of 10^4 steps."""
    out = []
    code = ("import json; from dualopt.simulate import run_config; "
            "r = run_config(dict(plant='eq3.37', controller='dual-projection', alpha=0.1, lam=1.0, steps=20), "
            "engine='compiled'); print(json.dumps(r.meta))")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    t_proc = time.perf_counter() - t0
    meta = {}
    if proc.returncode == 0:
        meta = json.loads(proc.stdout.strip().splitlines()[-1])
    load = meta.get("compile_or_load_s")
    out.append(CaseResult("compiled-cache-load (fresh process)", 1, 20, t_proc, (load or float("nan")) * 1e6, "us",
                          target="<= 1 s load", met=None if load is None else load <= 1.0,
                          notes={"numba_cache": meta.get("numba_cache"), "process_wall_s": t_proc}))
    log(f"  fresh process, warm cache: loop load {load} s ({meta.get('numba_cache')}), process {t_proc:.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "dualopt", "simulate", "--controller", "dual-projection", "--alpha", "0.1",
               "--lam", "1", "--steps", "10000", "--engine", "compiled", "--out", os.path.join(tmp, "r.json")]
        walls = []
        for _ in range(max(1, p["repeat"])):
            t0 = time.perf_counter()
            ok = subprocess.run(cmd, capture_output=True, timeout=600).returncode == 0
            walls.append(time.perf_counter() - t0)
        wall = float(np.median(walls))
    out.append(CaseResult("cli-simulate-10^4-steps (fresh process, warm cache)", 1, 10_000, wall, wall * 1e6, "us",
                          target="<= 2 s wall", met=ok and wall <= 2.0, notes={"command": " ".join(cmd[1:-2])}))
    log(f"  dualopt simulate --steps 10000 --engine compiled: {wall:.2f} s wall")
    return out


#: registered laws the fast engine is not asked to run (issue 13, item 3), with the reason
NOT_ASKED_ON_ENGINE = {"dual-horizon": "its own compiled Newton solver (dualopt.horizon_kernel; the horizon-* rows)"}


def _compiled_rows(p, log, batch_us, single_us):
    """The compiled batch (1 thread, every core), the anchor, and a single run of every law."""
    from dualopt import compiled
    from dualopt.registry import CONTROLLERS, load_all
    from dualopt.simulate import RunConfig, run_config, simulate

    import numba

    out = []
    R, N = p["batch_runs"], p["batch_steps"]
    rec = ("y", "y_ref", "u", "theta_hat", "theta_true")
    cfg = dict(BASE, steps=N, runs=R, noise_std=0.02, seed=list(range(R)))
    plant, est, ctrl, kw = RunConfig.from_dict(cfg).build()
    kw.update(theta0=_random_theta0(R), engine="compiled")
    threads = compiled.default_threads()
    rows = {}
    for n in sorted({1, threads}):
        t_b, res_c = _with_threads(n, lambda: timed(lambda: simulate(plant, est, ctrl, **kw, record=rec),
                                                    repeat=p["repeat"]))
        rows[n] = (t_b, res_c.meta.get("threads"))
    check_R = min(R, 200)
    kw_c = dict(kw, theta0=kw["theta0"][:check_R], runs=check_R, seed=list(range(check_R)), engine="numpy")
    ref = simulate(plant, est, ctrl, **kw_c, record=("y", "u"))
    res_c = simulate(plant, est, ctrl, **dict(kw_c, engine="compiled"), record=("y", "u"))
    diff = float(max(np.max(np.abs(res_c.series["y"] - ref.series["y"])),
                     np.max(np.abs(res_c.series["u"] - ref.series["u"]))))
    for n, (t_n, used_n) in rows.items():
        us = t_n / (R * N) * 1e6
        log(f"  closed-loop-batch-compiled, {n} thread(s) asked, {used_n} used: {us:.3f} us/run-step "
            f"(numpy {batch_us:.3f})")
        out.append(CaseResult(f"closed-loop-batch-compiled ({n} thread(s) asked, {used_n} used)", R, N,
                              t_n, us, reference="closed-loop-batch-metrics (numpy, 1 thread)",
                              ratio=batch_us / us, target="<= 0.5 us/run-step", met=us <= 0.5,
                              notes={"engine": "compiled", "numba": numba.__version__, "threads": used_n,
                                     "record": list(rec), "max_abs_diff_vs_numpy": diff,
                                     "compared_runs": check_R}))
    log(f"  max |compiled - numpy| = {diff:.2g} over {check_R} runs")
    # the hand-written anchor: same problem, same runs, same thread counts
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import anchor

    y_ref = simulate(plant, est, ctrl, **dict(kw, runs=1, theta0=kw["theta0"][:1], seed=[0]),
                     record=("y_ref",)).series["y_ref"][0]
    th0 = kw["theta0"]
    anchor.run(th0[:2], y_ref[:5], 0.1, 1.0)  # compile
    ya, ua = anchor.run(th0[:check_R], y_ref, 0.1, 1.0)
    noiseless = dict(cfg, noise_std=0.0, runs=check_R, seed=list(range(check_R)))
    pl0, es0, ct0, kw0 = RunConfig.from_dict(noiseless).build()
    kw0.update(theta0=th0[:check_R], engine="compiled")
    eng = simulate(pl0, es0, ct0, **kw0, record=("y", "u"))
    diff_a = float(max(np.max(np.abs(ya - eng.series["y"])), np.max(np.abs(ua - eng.series["u"]))))
    pl1, es1, ct1, kw1 = RunConfig.from_dict(dict(noiseless, runs=R, seed=list(range(R)))).build()
    kw1.update(theta0=th0, engine="compiled")
    for n in sorted({1, threads}):
        # interleaved (anchor, engine, anchor, engine, ...): both sides see the same moments of a shared machine
        t_a, t_e, c_a, c_e = _interleaved(lambda: anchor.run(th0, y_ref, 0.1, 1.0, threads=n),
                                lambda: _with_threads(n, lambda: simulate(pl1, es1, ct1, **kw1, record=("y", "u"))),
                                max(3, p["repeat"]))
        a_us, e_us = t_a / (R * N) * 1e6, t_e / (R * N) * 1e6
        log(f"  anchor (hand-written numba, {n} thread(s)): {a_us:.3f} us/run-step; engine {e_us:.3f}: "
            f"{e_us / a_us:.2f}x the anchor (CPU time: {c_e / c_a:.2f}x); max |engine - anchor| = {diff_a:.2g}")
        out.append(CaseResult(f"engine / hand-written anchor ({n} thread{'s' if n != 1 else ''})", R, N, t_e, e_us,
                              reference=f"anchor {a_us:.3f} us/run-step", ratio=e_us / a_us,
                              target="<= 1.3x the anchor", met=e_us / a_us <= 1.3,
                              notes={"anchor_us": a_us, "max_abs_diff_vs_anchor": diff_a, "record": ["y", "u"],
                                     "threads": n, "repeats": max(3, p["repeat"]), "timing": "interleaved medians",
                                     "cpu_ratio": c_e / c_a, "anchor_cpu_s": c_a, "engine_cpu_s": c_e,
                                     "specialisation": eng.meta.get("specialisation"), "lower_is_better": True}))
    # the core's limit for a loop that takes one run at a time: the anchor on two runs in lock-step (1 thread)
    y2, u2 = anchor.run(th0[:check_R], y_ref, 0.1, 1.0, lanes=2)
    same = bool(np.array_equal(y2, ya) and np.array_equal(u2, ua))
    t_1, t_2, _, _ = _interleaved(lambda: anchor.run(th0, y_ref, 0.1, 1.0),
                                  lambda: anchor.run(th0, y_ref, 0.1, 1.0, lanes=2), max(3, p["repeat"]))
    l1_us, l2_us = t_1 / (R * N) * 1e6, t_2 / (R * N) * 1e6
    log(f"  anchor, two runs in lock-step (1 thread): {l2_us:.3f} us/run-step, {l1_us / l2_us:.2f}x faster than the "
        f"anchor ({l1_us:.3f}); y and u bit-identical: {same}")
    out.append(CaseResult("hand-written anchor, two runs in lock-step (1 thread)", R, N, t_2, l2_us,
                          reference=f"anchor {l1_us:.3f} us/run-step", ratio=l1_us / l2_us,
                          notes={"anchor_us": l1_us, "bit_identical_to_anchor": same, "threads": 1,
                                 "repeats": max(3, p["repeat"]), "timing": "interleaved medians",
                                 "meaning": "how far a loop taking one run at a time is from the core's limit"}))
    # every law on the fast engine, single run of 10^4 steps (the others run on the numpy engine only)
    steps = 500 if p is QUICK else 10_000
    for name, c in LAW_CONFIGS.items():
        c = {k: v for k, v in c.items() if v is not None}
        meta = run_config(dict(c, steps=20), engine="compiled").meta  # this law's specialisation: compile or load
        cpu: list[float] = []
        n_events: list[int] = []
        law_steps, law_runs, shape_why = LAW_SHAPES.get(name, (steps, 1, None))

        def one_run(read_events=False):
            c0 = time.process_time()
            res = _with_threads(1, lambda: run_config(dict(c, steps=law_steps, runs=law_runs), engine="compiled"))
            if read_events:  # the events are built when first read (EventList): a user who reads them pays this
                n_events.append(len(res.events))
            cpu.append(time.process_time() - c0)

        t_s, _ = timed(one_run, repeat=1 if p is QUICK else 5)
        run_steps = law_steps * law_runs
        s_us = t_s / run_steps * 1e6
        cpu_us = float(np.median(cpu)) / run_steps * 1e6
        cpu.clear()
        t_ev, _ = timed(lambda: one_run(read_events=True), repeat=1 if p is QUICK else 5)
        ev_us, ev_cpu_us = t_ev / run_steps * 1e6, float(np.median(cpu)) / run_steps * 1e6
        log(f"  single run, {name}: {s_us:.2f} us/step wall, {cpu_us:.2f} CPU ({meta['specialisation']}: "
            f"{meta['numba_cache']}, {meta['compile_or_load_s']} s); its {n_events[-1]} events read too: "
            f"{ev_us:.2f} us/step wall, {ev_cpu_us:.2f} CPU")
        out.append(CaseResult(f"single-run-compiled {name}", law_runs, law_steps, t_s, s_us, "us/step",
                              reference="closed-loop-single (numpy)", ratio=single_us / s_us,
                              target="<= 5 us/step", met=s_us <= 5.0,
                              notes={"api": "run_config(cfg, engine='compiled')", "cpu_us_per_step": cpu_us,
                                     "cpu_vs_wall": "CPU time of this process: what the run costs on a core "
                                                    "of its own; wall time includes waiting on a loaded machine",
                                     "specialisation": meta["specialisation"], "numba_cache": meta["numba_cache"],
                                     "compile_or_load_s": meta["compile_or_load_s"],
                                     "events": "built when first read; not read in this row",
                                     "with_events_read_us_per_step": ev_us,
                                     "with_events_read_cpu_us_per_step": ev_cpu_us, "n_events": n_events[-1],
                                     **({"shape": shape_why} if shape_why else {})}))
        out.append(CaseResult(f"specialisation {name}: {'load' if meta['numba_cache'] == 'hit' else 'compile'}",
                              1, 0, meta["compile_or_load_s"] or 0.0, meta["compile_or_load_s"] or float("nan"),
                              f"s ({meta['numba_cache']})",
                              notes={"specialisation": meta["specialisation"],
                                     "what": "first call of this (law, estimator, n, m) loop in this process: "
                                             "a disk-cache load (hit) or a compile (miss; callees another "
                                             "specialisation compiled already are shared)"}))
    numpy_only = []
    load_all()  # the multistep controllers register when their module is imported
    for name in sorted(CONTROLLERS):
        if name in LAW_CONFIGS or name == "certainty-equivalence":
            continue
        numpy_only.append(name)
    # issue 13 asks for every registered law on the fast engine but dual-horizon (its own compiled Newton solver,
    # the horizon-* rows); the others still on the numpy engine only are what it lacks
    missing = [name for name in numpy_only if name not in NOT_ASKED_ON_ENGINE]
    out.append(CaseResult("laws not on the fast engine", 0, 0, 0.0, float("nan"), "",
                          target="every registered law but dual-horizon <= 5 us/step", met=not missing,
                          notes={"numpy_engine_only": numpy_only, "missing": missing,
                                 "not_asked": dict(NOT_ASKED_ON_ENGINE)}))
    log(f"  numpy engine only: {', '.join(numpy_only)}; of them not asked on the fast engine: "
        f"{', '.join(n for n in numpy_only if n in NOT_ASKED_ON_ENGINE) or 'none'}")
    return out


_SPECIALISE_CODE = """
import json, sys, time
t0 = time.perf_counter()
from dualopt.simulate import run_config
sys.path.insert(0, {here!r})
import cases
print(json.dumps({{"import_s": time.perf_counter() - t0}}), flush=True)
for name, c in cases.LAW_CONFIGS.items():
    c = {{k: v for k, v in c.items() if v is not None}}
    t = time.perf_counter()
    meta = run_config(dict(c, steps=20), engine="compiled").meta
    print(json.dumps(dict(meta, law=name, wall_s=time.perf_counter() - t)), flush=True)
"""


def case_compile_times(p, log):
    """Every law's specialisation compiled with an empty disk cache, then loaded in a fresh process.

    Two subprocesses on a temporary ``$DUALOPT_CACHE_DIR``: the first compiles the laws in
    :data:`LAW_CONFIGS` order (a law's callees that an earlier law compiled are loaded, not
    compiled again), the second loads each from the then warm cache. Only with
    ``dualopt bench --compile-times`` (a few minutes on two cores).
    """
    out = []
    code = _SPECIALISE_CODE.format(here=str(Path(__file__).resolve().parent))
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, DUALOPT_CACHE_DIR=tmp)
        for phase in ("compile (empty cache)", "load (fresh process, warm cache)"):
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=1800)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                log(f"  {phase}: failed: {proc.stderr.strip().splitlines()[-1:]}")
                continue
            lines = [json.loads(x) for x in proc.stdout.strip().splitlines()]
            total = 0.0
            for d in lines[1:]:
                total += d["compile_or_load_s"]
                out.append(CaseResult(f"{phase}: {d['law']}", 1, 0, d["compile_or_load_s"], d["compile_or_load_s"],
                                      f"s ({d['numba_cache']})", notes={"specialisation": d["specialisation"],
                                                                        "first_run_wall_s": d["wall_s"]}))
            log(f"  {phase}: {total:.1f} s over {len(lines) - 1} specialisations; process {wall:.1f} s "
                f"(import {lines[0]['import_s']:.2f} s)")
            out.append(CaseResult(f"{phase}: all laws", len(lines) - 1, 0, total, total, "s",
                                  notes={"process_wall_s": wall, "import_s": lines[0]["import_s"]}))
    return out


def _beside(filename: str):
    """A benchmark module loaded from beside this file (benchmarks/horizon.py, benchmarks/optimal.py)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"dualopt_benchmark_{Path(filename).stem}",
                                                  Path(__file__).with_name(filename))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _horizon_cases(p, log):
    """The dual-horizon rows of benchmarks/horizon.py (loaded beside this file)."""
    return _beside("horizon.py").cases(log, quick=p is QUICK)


def run_all(quick: bool = False, log=print, compile_times: bool = False) -> list:
    """Every case, in order; returns the list of :class:`dualopt.bench.CaseResult`.

    ``compile_times``: also compile every law's specialisation with an empty cache and load
    it in a fresh process (:func:`case_compile_times`).
    """
    p = QUICK if quick else FULL
    out = []
    if compile_times:
        log("compiled engine: every specialisation, empty cache then warm")
        out += case_compile_times(p, log)
    log(f"dualopt bench ({'quick' if quick else 'full'}): closed loop")
    out += case_closed_loop(p, log)
    log("dual solve vs IPOPT")
    out += case_dual_solve(p, log)
    log("batch == single")
    out += case_equality(p, log)
    by = {r.case: r.per_unit_us for r in out}
    log("compiled engine")
    out += case_compiled(p, log, by["closed-loop-batch-metrics"], by["closed-loop-single"])
    log("dual-horizon: batched Newton vs IPOPT (benchmarks/horizon.py, issue 14)")
    out += _horizon_cases(p, log)
    log("optimal dual control: DP and study (benchmarks/optimal.py, issue 19)")
    out += _beside("optimal.py").cases(log, quick=p is QUICK)
    if p["sweep"]:
        out += case_sweep(p, log)
    return out


if __name__ == "__main__":  # pragma: no cover
    from dualopt.bench import cmd_bench

    import argparse

    ap = argparse.ArgumentParser(description="dualopt benchmark cases")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="bench.json")
    a = ap.parse_args()
    a.cases = __file__
    sys.exit(cmd_bench(a))
