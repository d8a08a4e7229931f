"""Chapter 4 experiments: the root loci of (4.15), Figs. 4.1 and 4.2.

Reproduces Fig. 4.1 (case 1, sqrt(lambda/alpha) < M) and Fig. 4.2 (case 2,
sqrt(lambda/alpha) > M). (4.15) is :math:`1 + G(u) = 0` with

.. math:: G(u) = \\frac{\\alpha u (M + u^2)^2 - \\lambda u}{(M + u^2)^2 (\\hat b_1^2 u + \\hat b_1 \\epsilon)},

so the locus parameter is the gain ``alpha`` at a fixed ratio
``lambda / alpha`` (which fixes the zeros): the closed-loop points are the
roots of the generated stationarity quintic (3.22)
(``dualopt._generated.dual_projection.quintic``) with ``alpha = K`` and
``lambda = K * ratio``, K swept over a log grid. Poles: u_c (4.10) and the
double pair +-j sqrt(M); zeros: 0 and u^2 = -M +- sqrt(lambda/alpha). The
bracket (u_c, u_l) of Lemma 1 is the generated ``bounds`` (4.10)-(4.11).
The check of Lemma 1 ("one and only one solution between u_c and u_l", and
it is the minimiser of V) is made for every K on the locus.
"""

from __future__ import annotations

import numpy as np

from dualopt.experiments.base import Check, Experiment, pyplot, register


def root_locus(quintic, bounds, cost, args: dict, ratio: float, gains: np.ndarray) -> dict:
    """Roots of ``quintic(**args, alpha=K, lam=K*ratio)`` for every gain K.

    Parameters
    ----------
    quintic, bounds, cost : generated functions
        ``quintic(..., alpha, lam, M) -> (..., 6)``, ``bounds -> (u_c, u_l)``,
        ``cost(u, ..., alpha, lam, M)``.
    args : dict
        The law's other arguments (``b1, free_err, M`` or ``s1, s0, M``).
    ratio : float
        lambda / alpha, fixed along the locus.
    gains : array
        The locus parameter K = alpha.

    Returns
    -------
    dict: ``roots_real``, ``roots_imag`` (K, 5), ``u_c``, ``u_l``, per-K ``n_in_bracket``,
    ``minimiser`` (global minimiser of V over the real roots), ``minimiser_in_bracket``.
    """
    K = np.asarray(gains, float)
    coeffs = quintic(**args, alpha=K, lam=K * ratio)
    roots = np.array([np.roots(c) for c in coeffs])
    u_c, u_l = bounds(**args, alpha=K[0], lam=K[0] * ratio)
    u_c, u_l = float(u_c), float(u_l)
    lo, hi = min(u_c, u_l), max(u_c, u_l)
    tol = 1e-9 * (1 + abs(lo) + abs(hi))
    n_in, mins, in_br = [], [], []
    for i, r in enumerate(roots):
        real = r[np.abs(r.imag) < 1e-7 * (1 + np.abs(r.real))].real
        inside = real[(real >= lo - tol) & (real <= hi + tol)]
        n_in.append(int(np.unique(np.round(inside, 9)).size))
        vals = cost(real, **{k: v for k, v in args.items()}, alpha=K[i], lam=K[i] * ratio)
        umin = float(real[np.argmin(vals)])
        mins.append(umin)
        in_br.append(bool(lo - tol <= umin <= hi + tol))
    return {"gains": K, "roots_real": roots.real, "roots_imag": roots.imag, "u_c": u_c, "u_l": u_l, "n_in_bracket": np.array(n_in),
            "minimiser": np.array(mins), "minimiser_in_bracket": np.array(in_br)}


def judge_locus(p, runs, data) -> list[Check]:
    """Lemma 1 on every point of the locus, and the case condition."""
    n_in = np.asarray(data["n_in_bracket"])
    inb = np.asarray(data["minimiser_in_bracket"])
    case_ok = (np.sqrt(p["lam_over_alpha"]) < p["M"]) == (p["case"] == 1)
    return [
        Check(f"case {p['case']} condition on sqrt(lambda/alpha) vs M", bool(case_ok),
              {"sqrt_lam_over_alpha": float(np.sqrt(p["lam_over_alpha"])), "M": p["M"], "u_c": data["u_c"],
               "u_l": data["u_l"]}),
        Check("one and only one real root between u_c and u_l for every gain on the locus",
              bool(np.all(n_in == 1)), {"gains": int(n_in.size), "min_count": int(n_in.min()),
                                        "max_count": int(n_in.max())}),
        Check("that root is the minimiser of V (over all real stationary points)", bool(np.all(inb)),
              {"gains_with_minimiser_outside": int(np.sum(~inb))}),
    ]


def plot_locus(outcome, path, title: str):
    plt = pyplot()
    d = outcome.data
    fig, ax = plt.subplots(figsize=(6.5, 5))
    roots = np.asarray(d["roots_real"]) + 1j * np.asarray(d["roots_imag"])
    K = np.asarray(d["gains"])
    for j in range(roots.shape[1]):
        ax.scatter(roots[:, j].real, roots[:, j].imag, c=np.log10(K), s=4, cmap="viridis")
    M = outcome.params["M"]
    r = outcome.params["lam_over_alpha"]
    poles = [d["u_c"], 1j * np.sqrt(M), -1j * np.sqrt(M)]
    ax.plot([q.real if isinstance(q, complex) else q for q in poles],
            [q.imag if isinstance(q, complex) else 0 for q in poles], "kx", ms=9, label="poles: u_c, +-j sqrt(M) (double)")
    zeros = np.roots(np.polymul([1, 0], np.polysub(np.polymul([1, 0, M], [1, 0, M]), [r])))
    ax.plot(zeros.real, zeros.imag, "o", mfc="none", mec="k", ms=8, label="zeros: 0, u^2 = -M +- sqrt(lam/alpha)")
    ax.axvline(d["u_c"], color="C3", lw=0.8, ls="--", label=f"u_c = {d['u_c']:.3g}")
    ax.axvline(d["u_l"], color="C2", lw=0.8, ls="--", label=f"u_l = {d['u_l']:.3g}")
    ax.set_xlabel("Re u(k-1)")
    ax.set_ylabel("Im u(k-1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=9)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _locus_experiment(fig: str, case: int, caption: str, ratio: float):
    def compute(p, runs):
        from dualopt._generated import dual_projection as dp

        gains = np.logspace(np.log10(p["gain_min"]), np.log10(p["gain_max"]), int(p["gain_points"]))
        return root_locus(dp.quintic, dp.bounds, dp.cost, {"b1": p["b1"], "free_err": p["free_err"], "M": p["M"]},
                          p["lam_over_alpha"], gains)

    params = {"case": case, "b1": 1.0, "free_err": -2.0, "M": 2.0, "lam_over_alpha": ratio, "gain_min": 1e-3,
              "gain_max": 1e3, "gain_points": 121}
    notes = {"case": f"stated: case {case} of (4.15)",
             "b1": "assumed: b1_hat (the figure is a sketch without numbers)",
             "free_err": "assumed: C_hat'z - y* (u_c = 2)", "M": "assumed: M = 1 + z'z",
             "lam_over_alpha": f"assumed: lambda/alpha = {ratio:g} (sqrt {np.sqrt(ratio):g} "
                               f"{'<' if case == 1 else '>'} M = 2, as case {case} requires)",
             "gain_min": "assumed: smallest locus gain alpha", "gain_max": "assumed: largest locus gain alpha",
             "gain_points": "assumed: number of gains (log grid)"}
    return Experiment(
        id=fig, caption=caption, section="4.4 i), Lemma 1",
        claim="The root loci of (4.15) include all possible locations of u(k-1); with u(k-1) real and of the sign "
              "of u_c there is one and only one solution between u_c (4.10) and u_l (4.11), and it is the optimal "
              "input.",
        params=params, notes=notes, compute=compute, judge=judge_locus,
        plot=lambda o, path: plot_locus(o, path, f"{fig}: root locus of (4.15), case {case}; colour = log10 alpha"),
        chapter=4)


register(_locus_experiment("fig4.1", 1, "Fig. 4.1 The root loci of (4.15) for case 1.", 1.0),
         "Reproduces Fig. 4.1: root locus of (4.15), case 1 (sqrt(lambda/alpha) < M), u_c and u_l marked.")
register(_locus_experiment("fig4.2", 2, "Fig. 4.2 The root loci of (4.15) for case 2.", 100.0),
         "Reproduces Fig. 4.2: root locus of (4.15), case 2 (sqrt(lambda/alpha) > M), u_c and u_l marked.")
