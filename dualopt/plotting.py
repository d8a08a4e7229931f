"""Figures of closed-loop results (matplotlib, non-interactive backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_runs(runs: dict, path: str | Path | None = None, title: str | None = None, styles: dict | None = None,
              param_names: list[str] | None = None):
    """Output vs reference, input, and parameter estimates of several runs.

    Parameters
    ----------
    runs : dict of label -> SimulationResult
    path : file to save (PNG), optional
    styles : dict of label -> matplotlib line style (e.g. ``"-"``, ``":"``, ``"-."``),
        to follow the thesis's line styles where it names them.
    param_names : names of the parameters (default a1..an, b1..bm).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    styles = styles or {}
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ref_drawn = False
    for idx, (label, res) in enumerate(runs.items()):
        s = res.series
        ls = styles.get(label, ["-", ":", "-.", "--"][idx % 4])
        color = f"C{idx}"
        if not ref_drawn:
            axes[0].plot(s["k"], s["y_ref"], color="0.6", lw=1.0, label="y* (reference)")
            ref_drawn = True
        axes[0].plot(s["k"], s["y"], ls, color=color, lw=1.2, label=label)
        axes[1].plot(s["k"], s["u"], ls, color=color, lw=1.0, label=label)
        th = np.asarray(s["theta_hat"])
        p = th.shape[1] if th.ndim == 2 else 0
        names = param_names or _param_names(res, p)
        for i in range(p):
            axes[2].plot(s["k"], th[:, i], ls, color=f"C{(idx + i) % 10}", lw=1.0,
                         label=f"{label}: {names[i]}" if len(runs) > 1 else names[i])
        if idx == 0 and p:
            tt = np.asarray(s["theta_true"])
            for i in range(p):
                axes[2].plot(s["k"], tt[:, i], color="0.3", lw=0.6, ls="--")
    axes[0].set_ylabel("output y(k)")
    axes[1].set_ylabel("input u(k-1)")
    axes[2].set_ylabel("estimates (true: dashed grey)")
    axes[2].set_xlabel("k")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        from dualopt.atomic import save_figure

        save_figure(fig, path, dpi=110)
        plt.close(fig)
    return fig


def _param_names(res, p: int) -> list[str]:
    try:
        n = len(res.config["resolved"]["plant"]["a"])
    except (KeyError, TypeError):
        n = p // 2
    return [f"a{i + 1}" for i in range(n)] + [f"b{j + 1}" for j in range(p - n)]
