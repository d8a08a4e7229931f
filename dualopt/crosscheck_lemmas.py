"""Cross-check of the bounds lemmas over random per-step problems.

Lemma 1 of chapter 4 (and its chapter-5 and chapter-6 counterparts) states
that the minimiser of the dual cost is the one and only root of dV/du that
lies between the printed bounds: u_c (4.10) and u_l (4.11) for the
projection law (4.4)/(4.9); u_pol (5.15) and u_zero (5.18) for least squares
(5.11)/(5.13); u_c (6.14) and u_l (6.16)-(6.19) for pole placement
(6.3b)/(6.8). :func:`lemma_crosscheck` draws random problems (documented
distributions, seeded), builds the :class:`dualopt.problem.StepProblem` from
the generated code and counts, per law:

``bracket_valid``
    dV/du changes sign over the bounds (a root exists between them);
``global_in_bracket``
    the global minimiser (all real roots of the quintic,
    :meth:`StepProblem.global_minimiser`) lies between the bounds;
``multiple_roots``
    the bracket holds more than one distinct real root of the quintic
    ("only one solution" fails);
``bracketed_is_global``
    the bracketing solver's root is the global minimiser (to 1e-9 in u, or
    no worse in V to 1e-12 relative).

With ``dual-ls`` the law is also checked with the bounds *as printed*
(``dual-ls (printed 5.18)``, :func:`printed_ls_problem`): the printed (5.18)
is an erratum of the equation ledger, and this mode counts how often it fails
to bracket.

Every sample where one of the lemma's claims fails is a counterexample;
the first ``keep`` of each kind are saved with ``StepProblem.to_dict`` so
they can be rebuilt (:meth:`StepProblem.from_dict`). Nothing is filtered:
the counts are what the generated bounds give.
"""

from __future__ import annotations

import importlib

import numpy as np

from dualopt import solver as _solver
from dualopt.errors import ConfigError
from dualopt.problem import StepProblem

GEN = "dualopt._generated."

#: law -> (generated module, parameter names, bound names, equations)
LAWS = {
    "dual-projection": ("dual_projection", ("b1", "free_err", "alpha", "lam", "M"), ("u_c", "u_l"),
                        "(4.4), (4.9); bounds (4.10), (4.11)"),
    "dual-ls": ("dual_ls", ("b1", "free_err", "alpha", "lam", "P_bb", "Pbc_z", "zPccz"), ("u_pol", "u_zero"),
                "(5.11), (5.13); bounds (5.15), (5.18) (derived form)"),
    "dual-pole-placement": ("dual_pole_placement", ("s1", "s0", "alpha", "lam", "M"), ("u_c", "u_l"),
                            "(6.3b), (6.8); bounds (6.14)-(6.19)"),
}

#: The sampling distributions (stored in the JSON).
DISTRIBUTIONS = {
    "b1, s1": "random sign times log-uniform on [1e-2, 1e1]",
    "free_err, s0": "normal(0, 1) times log-uniform scale on [1e-2, 1e1]",
    "alpha": "log-uniform on [1e-3, 1e1]",
    "lam": "log-uniform on [1e-3, 1e3]",
    "M": "1 + log-uniform on [1e-3, 1e2]  (M = 1 + z'z)",
    "P_bb, zPccz": "log-uniform on [1e-3, 1e2]",
    "Pbc_z": "rho sqrt(P_bb zPccz), rho uniform on (-1, 1)  (P positive definite)",
}


def _loguniform(rng, lo, hi, size):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def random_params(law: str, R: int, rng: np.random.Generator) -> dict:
    """``R`` random parameter sets of a law (see :data:`DISTRIBUTIONS`)."""
    sgn = np.where(rng.random(R) < 0.5, -1.0, 1.0)
    lead = sgn * _loguniform(rng, 1e-2, 1e1, R)
    free = rng.standard_normal(R) * _loguniform(rng, 1e-2, 1e1, R)
    alpha = _loguniform(rng, 1e-3, 1e1, R)
    lam = _loguniform(rng, 1e-3, 1e3, R)
    if law == "dual-projection":
        return {"b1": lead, "free_err": free, "alpha": alpha, "lam": lam, "M": 1 + _loguniform(rng, 1e-3, 1e2, R)}
    if law == "dual-ls":
        P_bb = _loguniform(rng, 1e-3, 1e2, R)
        zPccz = _loguniform(rng, 1e-3, 1e2, R)
        Pbc_z = rng.uniform(-1, 1, R) * np.sqrt(P_bb * zPccz)
        return {"b1": lead, "free_err": free, "alpha": alpha, "lam": lam, "P_bb": P_bb, "Pbc_z": Pbc_z,
                "zPccz": zPccz}
    if law == "dual-pole-placement":
        return {"s1": lead, "s0": free, "alpha": alpha, "lam": lam, "M": 1 + _loguniform(rng, 1e-3, 1e2, R)}
    raise ValueError(f"no random problems for {law!r}; known: {', '.join(LAWS)}")


def make_problem(law: str, params: dict, k: int = -1, u_max: float | None = None) -> StepProblem:
    """The StepProblem of a quintic law from its parameters (generated cost, quintic, bounds)."""
    modname, names, bnames, _ = LAWS[law]
    mod = importlib.import_module(GEN + modname)
    a = [np.asarray(params[n], float) for n in names]
    R = a[0].shape[0]
    with np.errstate(all="ignore"):
        q = np.broadcast_to(np.asarray(mod.quintic(*a), float), (R, 6))
        b = tuple(np.broadcast_to(np.asarray(x, float), (R,)) for x in mod.bounds(*a))
    ref = GEN + modname
    return StepProblem(law=law, cost_ref=ref + ":cost", dcost_ref=ref + ":dcost",
                       d2cost_ref=ref + ":d2cost" if hasattr(mod, "d2cost") else None, param_names=names,
                       params={n: params[n] for n in names}, quintic=q, bounds=b, bound_names=bnames, k=k,
                       u_max=u_max)


def random_problem(law: str, R: int, rng: np.random.Generator | int | None = None) -> StepProblem:
    """A StepProblem with ``R`` random runs of a law (:func:`random_params`)."""
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    return make_problem(law, random_params(law, R, rng))


def roots_in_bracket(prob: StepProblem, rtol: float = 1e-9) -> np.ndarray:
    """(R,) number of distinct real roots of the quintic in [lo, hi] (ends included to rtol)."""
    roots = _solver.real_roots(prob.quintic)
    lo, hi = prob.lo[:, None], prob.hi[:, None]
    tol = rtol * (1 + np.maximum(np.abs(lo), np.abs(hi)))
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(roots) & (roots >= lo - tol) & (roots <= hi + tol)
    r = np.where(inside, roots, np.nan)
    r = np.sort(r, axis=1)
    with np.errstate(invalid="ignore"):
        distinct = np.isfinite(r[:, :1]).astype(int).ravel() + np.sum(
            np.isfinite(r[:, 1:]) & (np.diff(r, axis=1) > tol), axis=1)
    return distinct


def _conditions(law: str, P: dict) -> dict:
    """Sub-populations named after the lemma's cases (the printed case conditions)."""
    with np.errstate(all="ignore"):
        if law == "dual-ls":
            two = P["zPccz"] < np.sqrt(P["P_bb"] * P["lam"] / P["alpha"]) - 1 + P["Pbc_z"] ** 2 / P["P_bb"]
            return {"case two of (5.18)": two, "case one of (5.18)": ~two}
        two = np.sqrt(P["lam"] / P["alpha"]) > P["M"]
        out = {"case two (sqrt(lam/alpha) > M)": two, "case one (sqrt(lam/alpha) < M)": ~two}
        if law == "dual-pole-placement":
            out.update({"s1 > 0": P["s1"] > 0, "s1 < 0": P["s1"] < 0})
        return out


def printed_ls_problem(prob: StepProblem) -> StepProblem | None:
    """The dual-ls problem with the bounds *as printed*: (5.15) and the printed (5.18).

    The printed (5.18) (transcribed in ``derive.printed``, an erratum in
    ``derive/PRINTED_VS_DERIVED.md``) gives, in its second case, a value of
    :math:`\\gamma = P_{bb}u + P_{bc}^Tz`, not of u. Evaluated here with
    :math:`C^Tz = \\epsilon` (free_err) and y* = 0 (only their difference
    enters). Returns None when ``derive.printed`` (sympy) is not importable.
    """
    try:
        import sympy

        from derive import printed as pr
    except Exception:
        return None
    syms = [pr.Cz, pr.y_ref, pr.b1, pr.alpha, pr.lam, pr.P_bb, pr.Pbc_z, pr.zPccz]
    P = prob.params
    args = [P["free_err"], np.zeros(prob.R), P["b1"], P["alpha"], P["lam"], P["P_bb"], P["Pbc_z"], P["zPccz"]]
    out = []
    for key in ("(5.15) u_pol", "(5.18) u_zero"):
        f = sympy.lambdify(syms, pr.PRINTED[key], "numpy")
        with np.errstate(all="ignore"):
            out.append(np.broadcast_to(np.asarray(f(*args), float), (prob.R,)).copy())
    sub = prob.subset(np.arange(prob.R))
    sub.bounds = tuple(out)
    sub.law = "dual-ls"
    sub.meta = {"bounds": "as printed: (5.15), (5.18)"}
    return sub


def check_law(law: str, samples: int, rng: np.random.Generator, keep: int = 20, tol_u: float = 1e-9,
              prob: StepProblem | None = None, equations: str | None = None) -> dict:
    """Counts and counterexamples of the lemma for one law (see the module docstring)."""
    if prob is None:
        prob = random_problem(law, samples, rng)
    valid = prob.bracket_valid()
    g = prob.global_minimiser()
    lo, hi = prob.lo, prob.hi
    tol = tol_u * (1 + np.maximum(np.abs(lo), np.abs(hi)))
    with np.errstate(invalid="ignore"):
        in_br = np.isfinite(g.u) & (g.u >= lo - tol) & (g.u <= hi + tol)
    n_in = roots_in_bracket(prob)
    res = prob.subset(np.arange(samples)).solve()
    ub = res.root
    with np.errstate(invalid="ignore"):
        same = np.abs(ub - g.u) <= tol_u * np.maximum(1, np.abs(g.u))
        no_worse = prob.V(np.nan_to_num(ub)) <= g.V + 1e-12 * (1 + np.abs(g.V))
    is_global = valid & np.isfinite(ub) & (same | no_worse)
    kinds = {
        "bracket-invalid": ~valid,
        "global-outside-bracket": valid & ~in_br,
        "multiple-roots-in-bracket": n_in > 1,
        "bracketed-not-global": valid & ~is_global,
    }
    examples = {}
    for kind, mask in kinds.items():
        rows = np.flatnonzero(mask)[:keep]
        ex = []
        for r in rows:
            d = prob.to_dict(int(r))
            d["check"] = {"global_u": float(g.u[r]), "global_V": float(g.V[r]), "bracketed_u": float(ub[r]),
                          "bracketed_status": _solver.STATUS_NAMES[int(res.status[r])],
                          "roots_in_bracket": int(n_in[r]), "n_real_roots": int(g.n_real[r]),
                          "real_roots": [float(x) for x in _solver.real_roots(prob.quintic[r:r + 1])[0]
                                         if np.isfinite(x)]}
            ex.append(d)
        examples[kind] = ex
    by_condition = {}
    for cname, cmask in _conditions(law, prob.params).items():
        by_condition[cname] = {"samples": int(cmask.sum()), "bracket_valid": int((valid & cmask).sum()),
                               "global_in_bracket": int((in_br & cmask).sum()),
                               "multiple_roots": int(((n_in > 1) & cmask).sum()),
                               "bracketed_is_global": int((is_global & cmask).sum())}
    return {
        "law": law, "equations": equations or LAWS[law][3], "samples": int(samples), "by_condition": by_condition,
        "bracket_valid": int(valid.sum()), "global_in_bracket": int(in_br.sum()),
        "multiple_roots": int((n_in > 1).sum()), "bracketed_is_global": int(is_global.sum()),
        "counterexamples": {k: int(m.sum()) for k, m in kinds.items()},
        "examples": examples,
    }


#: Random problems per law from which the lemma cross-check is timed on a pilot before it starts
#: (a smaller one is timed only when a time limit is set).
LEMMA_PILOT_MIN = 200_000
#: The pilot's two sizes (random problems of one law); the cost is fitted as ``a + b x samples``. The cost per
#: problem rises with the batch (its arrays leave the caches): measured on a quiet machine, 24 us per problem
#: between 500 and 4000 but 41 us between 32000 and 200000, so a pilot at (500, 4000) estimated 23 s for a
#: 200000-problem run that took 41 s. From 4000 and 32000 the estimate is about 1.25x low at 200000 (CPU
#: times measured one law after the other); the pilot then costs about 11 s, paid only from
#: :data:`LEMMA_PILOT_MIN` problems on (runs of 40 s or more) or when a time limit is set.
LEMMA_PILOT_SAMPLES = (4000, 32000)
#: The pilot's own seed: its draws never touch the cross-check's generator.
LEMMA_PILOT_SEED = 12345


def check_lemma_time(samples: int, laws, file=None) -> float | None:
    """Measure, print and check the time of :func:`lemma_crosscheck` before any problem is drawn.

    Each law is timed on :data:`LEMMA_PILOT_SAMPLES` random problems (median of
    :data:`dualopt.resources.PILOT_REPEATS` calls each, its own generator), fitted
    as ``a + b x samples``; ``dual-ls`` counts twice (its printed-bounds mode).
    Only for :data:`LEMMA_PILOT_MIN` samples or more, or when a time limit is set
    (:func:`dualopt.resources.time_limit`). Returns the estimate in seconds, or None.

    Raises
    ------
    ResourceError
        Naming ``--max-time``, when the estimate is over the limit.
    """
    import time

    from dualopt.resources import PILOT_REPEATS, check_time, time_limit

    if samples < LEMMA_PILOT_MIN and time_limit()[0] is None:
        return None
    rng = np.random.default_rng(LEMMA_PILOT_SEED)
    n1, n2 = LEMMA_PILOT_SAMPLES

    def timed(law: str, n: int) -> float:
        times = []
        for _ in range(PILOT_REPEATS):
            t0 = time.perf_counter()
            check_law(law, n, rng, keep=0)
            times.append(time.perf_counter() - t0)
        return sorted(times)[len(times) // 2]

    seconds, parts = 0.0, []
    for law in laws:
        check_law(law, 8, rng, keep=0)  # warm-up
        t1, t2 = timed(law, n1), timed(law, n2)
        b = max(t2 - t1, 0.0) / (n2 - n1)
        one = max(t1 - b * n1, 0.0) + b * samples
        seconds += one * (2 if law == "dual-ls" else 1)
        parts.append(f"{law} {t1:.3g} s and {t2:.3g} s")
    how = f"pilot of {n1} and {n2} problems per law: " + ", ".join(parts)
    check_time(seconds, f"the lemma cross-check ({samples:,} random problems per law)", how, "--samples", file)
    return seconds


def lemma_crosscheck(samples: int = 10000, seed: int = 0, laws=None, keep: int = 20) -> dict:
    """Lemma statistics for every law (one seeded generator, laws in order).

    Raises
    ------
    ConfigError
        ``samples`` not a count >= 1, a law not in :data:`LAWS` (naming
        ``--laws``), or (naming ``--max-memory``) more
        samples than the memory limit allows (checked before drawing any), or
        (naming ``--max-time``) an estimate over the time limit
        (:func:`check_lemma_time`, measured before drawing any).
    """
    from dualopt.resources import LEMMA_BYTES_PER_SAMPLE, check_memory
    from dualopt.validate import count

    samples = count(samples, "--samples")
    check_memory(samples * LEMMA_BYTES_PER_SAMPLE,
                 f"the lemma cross-check ({samples:,} random problems per law x {LEMMA_BYTES_PER_SAMPLE} B)",
                 "--samples")
    laws = list(LAWS) if laws is None else list(laws)
    for law in laws:  # every argument is checked here, once, before any work (the CLI passes them on)
        if law not in LAWS:
            raise ConfigError("--laws", f"unknown law {law!r}; known: {', '.join(LAWS)}")
    check_lemma_time(samples, laws)
    rng = np.random.default_rng(seed)
    out = {law: check_law(law, samples, rng, keep=keep) for law in laws}
    if "dual-ls" in laws:
        printed = printed_ls_problem(random_problem("dual-ls", samples, rng))
        if printed is not None:
            out["dual-ls (printed 5.18)"] = check_law("dual-ls", samples, rng, keep=keep, prob=printed,
                                                      equations="(5.11), (5.13); bounds (5.15), (5.18) as printed")
    return {"samples": int(samples), "seed": seed, "distributions": DISTRIBUTIONS,
            "tolerance": {"u": "1e-9 * (1 + max|bound|) for 'inside the bracket'; 1e-9 max(1,|u|) for 'same root'"},
            "laws": out}


def format_lemmas(rep: dict) -> str:
    """A plain-text table of :func:`lemma_crosscheck`."""
    head = f"{'law':30s} {'samples':>8s} {'valid':>8s} {'glob-in':>8s} {'>1 root':>8s} {'br=glob':>8s}"
    lines = [f"lemma cross-check: {rep['samples']} random problems per law, seed {rep['seed']}", head]
    for law, d in rep["laws"].items():
        lines.append(f"{law:30s} {d['samples']:8d} {d['bracket_valid']:8d} {d['global_in_bracket']:8d} "
                     f"{d['multiple_roots']:8d} {d['bracketed_is_global']:8d}")
        for cname, c in d.get("by_condition", {}).items():
            lines.append(f"  {cname:28.28s} {c['samples']:8d} {c['bracket_valid']:8d} {c['global_in_bracket']:8d} "
                         f"{c['multiple_roots']:8d} {c['bracketed_is_global']:8d}")
    lines.append("valid: dV/du changes sign over the bounds; glob-in: global minimiser inside the bounds; "
                 ">1 root: more than one real root inside; br=glob: bracketed root is the global minimiser")
    return "\n".join(lines)
