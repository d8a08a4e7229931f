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

from dualopt.experiments.base import Experiment, compare, fraction_check, pyplot, register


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


def judge_locus(phrases: tuple[str, str]):
    """The judge of a root-locus figure: Lemma 1 on every point of the locus (``phrases``: the two quoted parts)."""
    def judge(p, runs, data):
        n_in = np.asarray(data["n_in_bracket"])
        inb = np.asarray(data["minimiser_in_bracket"])
        lo, hi = sorted((data["u_c"], data["u_l"]))
        depth = np.minimum(np.asarray(data["minimiser"]) - lo, hi - np.asarray(data["minimiser"])) / max(hi - lo,
                                                                                                          1e-300)
        # a count of exact roots: no scale to a margin; the closest approach to an edge is reported
        inside = fraction_check("gains on the locus whose minimiser of V lies between u_c and u_l", int(np.sum(inb)),
                                int(inb.size), phrase=phrases[0],
                                closest_to_an_edge_share_of_bracket=float(np.min(depth)))
        return [
            inside,
            fraction_check("gains on the locus with one and only one real root between u_c and u_l",
                           int(np.sum(n_in == 1)), int(n_in.size), phrase=phrases[1],
                           min_count=int(n_in.min()), max_count=int(n_in.max())),
            compare(f"extension (set-up): case {p['case']}'s condition sqrt(lambda/alpha) "
                    f"{'<' if p['case'] == 1 else '>='} M", float(np.sqrt(p["lam_over_alpha"])),
                    "<" if p["case"] == 1 else ">=", float(p["M"]), extension=True, u_c=data["u_c"], u_l=data["u_l"]),
        ]

    return judge


def plot_locus(outcome, path, title: str):
    """Root locus of the stationarity polynomial over the locus gain (``outcome.data``), with its poles, zeros, u_c and u_l; written to ``path``."""
    from dualopt.experiments import figstyle

    plt = pyplot()
    d = outcome.data
    fig, ax = plt.subplots(figsize=(7.5, 5), layout="constrained")
    roots = np.asarray(d["roots_real"]) + 1j * np.asarray(d["roots_imag"])
    K = np.asarray(d["gains"])
    sc = None
    for j in range(roots.shape[1]):
        sc = ax.scatter(roots[:, j].real, roots[:, j].imag, c=np.log10(K), s=4, cmap="viridis")
    M = outcome.params["M"]
    r = outcome.params["lam_over_alpha"]
    ax.plot([d["u_c"], 0, 0], [0, np.sqrt(M), -np.sqrt(M)], "kx", ms=9, label="poles: u_c, +-j sqrt(M) (double)")
    zeros = np.roots(np.polymul([1, 0], np.polysub(np.polymul([1, 0, M], [1, 0, M]), [r])))
    ax.plot(zeros.real, zeros.imag, "o", mfc="none", mec="k", ms=8, label="zeros: 0, u^2 = -M +- sqrt(lam/alpha)")
    ax.axvline(d["u_c"], color="#d62728", lw=0.8, ls="--", label=f"u_c = {d['u_c']:.3g}")
    ax.axvline(d["u_l"], color="#2ca02c", lw=0.8, ls="--", label=f"u_l = {d['u_l']:.3g}")
    ax.set_xlabel("Re u(k-1)")
    ax.set_ylabel("Im u(k-1)")
    ax.grid(alpha=0.3)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="log10 alpha (locus gain)", pad=0.02)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncol=2, frameon=False)
    figstyle.finish(fig, path, title)


LOCUS_RANGES = {
    "b1": ([0.5, 1.0, 2.0], "b1_hat a factor 2 either side of 1 (the sketch has no numbers)"),
    "free_err": ([-2.0, -0.5, 0.5, 2.0], "eps = C_hat'z - y* of either sign, up to twice the reference amplitude"),
    "gains": ([[1e-3, 1e3, 121], [1e-4, 1e4, 161]], "six or eight decades of the locus gain around 1"),
}


def locus_ranges(case: int, M: float) -> dict:
    """The ranges of a locus figure: every value keeps the case's condition sqrt(lambda/alpha) vs M."""
    lim = M ** 2
    ratios = [0.25 * lim / 4, lim / 4, 0.75 * lim] if case == 1 else [1.5 * lim, 25 * lim / 4, 100 * lim / 4]
    return dict(LOCUS_RANGES,
                M=([1.5, 2.0, 3.0] if case == 1 else [1.25, 2.0, 3.0],
                   "M = 1 + z'z from a small regressor up, keeping the case's condition at the default ratio"),
                lam_over_alpha=(ratios, f"lambda/alpha inside case {case}: sqrt(lambda/alpha) "
                                        f"{'<' if case == 1 else '>'} M = {M:g}"))


def _locus_experiment(fig: str, case: int, caption: str, ratio: float):
    def compute(p, runs):
        from dualopt._generated import dual_projection as dp

        lo, hi, n = p["gains"]
        gains = np.logspace(np.log10(lo), np.log10(hi), int(n))
        return root_locus(dp.quintic, dp.bounds, dp.cost, {"b1": p["b1"], "free_err": p["free_err"], "M": p["M"]},
                          p["lam_over_alpha"], gains)

    params = {"case": case, "b1": 1.0, "free_err": -2.0, "M": 2.0, "lam_over_alpha": ratio,
              "gains": [1e-3, 1e3, 121]}
    notes = {"case": f"stated: case {case} of (4.15), 'First, sqrt(lambda/alpha) - M < 0 ... and second, "
                     "sqrt(lambda/alpha) - M > 0'",
             "b1": "assumed: b1_hat (the figure is a sketch without numbers)",
             "free_err": "assumed: C_hat'z - y* (u_c = -eps/b1)", "M": "assumed: M = 1 + z'z",
             "lam_over_alpha": f"assumed: lambda/alpha (sqrt {'<' if case == 1 else '>'} M, as case {case} requires)",
             "gains": "assumed: [smallest, largest, number] of the locus gains alpha (log grid)"}
    phrases = ("the optimal input u(k-1) lies between u_c(k-1) and u_i(k-1)", "only one solution exists between them")
    return Experiment(
        id=fig, caption=caption, section="4.4 i)", location="after Figs. 4.1 and 4.2",
        claim="From the above root loci, we can see that 1) the optimal input u(k-1) lies between u_c(k-1) and "
              "u_i(k-1) and only one solution exists between them.",
        params=params, notes=notes, ranges=locus_ranges(case, 2.0), compute=compute, judge=judge_locus(phrases),
        plot=lambda o, path: plot_locus(o, path, f"{fig}: {caption} Root locus of (4.15); colour = log10 alpha."),
        chapter=4)


register(_locus_experiment("fig4.1", 1, "Fig. 4.1 The root loci of (4.15) for case 1.", 1.0),
         "Reproduces Fig. 4.1: root locus of (4.15), case 1 (sqrt(lambda/alpha) < M), u_c and u_l marked.")
register(_locus_experiment("fig4.2", 2, "Fig. 4.2 The root loci of (4.15) for case 2.", 100.0),
         "Reproduces Fig. 4.2: root locus of (4.15), case 2 (sqrt(lambda/alpha) > M), u_c and u_l marked.")
