"""One look for every figure of ``dualopt reproduce``: fixed styles, wrapped titles, legends outside.

Every controller and every estimator has one colour and one line style
(:data:`CONTROLLER_STYLE`, :data:`ESTIMATOR_STYLE`), used in every figure:
a figure whose runs differ in the controller takes the controller's style, a
figure whose runs share the controller and differ in the estimator (chapter
7) takes the estimator's. The thesis's own line styles are the defaults:
dual laws solid and the STR dotted (section 3.5, Fig. 3.12), Goodwin dotted and
Padilla point-dash (section 5.5), 'error-free' solid and projection dashed
(captions of Figs. 7.2a-7.5).

:func:`finish` wraps the title to the figure's width, puts legends outside
the data (to the right of each axis) and saves; the file's format follows
its suffix (png, svg, pdf) and the resolution ``savefig.dpi``, which
:func:`dualopt.experiments.base.write_outcome` sets from ``--dpi``.
"""

from __future__ import annotations

import textwrap
from typing import Any

from dualopt.errors import ConfigError

#: controller -> (colour, line style)
CONTROLLER_STYLE = {
    "dual-projection": ("#1f77b4", "-"),
    "dual-gain": ("#2ca02c", "-"),
    "dual-ls": ("#9467bd", "-"),
    "dual-plant-model": ("#1f77b4", "-"),
    "dual-pole-placement": ("#1f77b4", "-"),
    "str": ("#ff7f0e", ":"),
    "goodwin": ("#d62728", ":"),
    "padilla": ("#e377c2", "-."),
    "pole-placement": ("#ff7f0e", ":"),
    "one-step-ahead": ("#17becf", "-"),
}
#: estimator -> (colour, line style), for figures comparing estimators under one controller
ESTIMATOR_STYLE = {
    "error-free": ("#1f77b4", "-"),
    "projection": ("#d62728", "--"),
    "rls": ("#9467bd", "-."),
}
#: the reference y* and the true parameters
REFERENCE_STYLE = ("0.55", "-")
TRUE_STYLE = ("0.25", "--")
#: extra line styles for several runs of one law (different weights): the colour keeps the law's hue
VARIANT_STYLES = ("-", "-.", (0, (5, 1.5)), (0, (1, 1)))
FORMATS = ("png", "svg", "pdf")
#: the resolutions a figure may be written at (dots per inch)
DPI_RANGE = (20, 1200)


def check_output(fmt: Any, dpi: Any, fields: tuple[str, str] = ("format", "dpi")) -> None:
    """Refuse a figure format or resolution that cannot be written, before any work starts.

    Parameters
    ----------
    fmt : str
        One of :data:`FORMATS`.
    dpi : int
        An integer in :data:`DPI_RANGE`.
    fields : tuple of str
        The names the error gives the two fields (the CLI's ``("--format", "--dpi")``).

    Raises
    ------
    ConfigError
        Naming the field that is wrong.
    """
    if fmt not in FORMATS:
        raise ConfigError(fields[0], f"must be one of {', '.join(FORMATS)}, got {fmt!r}")
    low, high = DPI_RANGE
    if not (isinstance(dpi, int) and low <= dpi <= high):
        raise ConfigError(fields[1], f"must be an integer in {low}..{high}, got {dpi!r}")


def run_styles(configs: dict[str, dict]) -> dict[str, tuple[tuple[float, ...], object]]:
    """Label -> (colour, line style) for the runs of one figure, from their configurations."""
    ctrls = {cfg.get("controller") for cfg in configs.values()}
    by_estimator = len(ctrls) == 1 and len({cfg.get("estimator") for cfg in configs.values()}) > 1
    out: dict[str, tuple[tuple[float, ...], object]] = {}
    seen: dict[tuple[str, str], int] = {}
    key: Any  # the run's controller or estimator name, None when its config has none
    for label, cfg in configs.items():
        table, key = (ESTIMATOR_STYLE, cfg.get("estimator")) if by_estimator else (CONTROLLER_STYLE,
                                                                                   cfg.get("controller"))
        colour, ls = table.get(key, ("0.4", "-"))
        if is_reference_run(label):
            colour, ls = "0.45", "--"
        n = seen.get((colour, ls), 0)
        seen[(colour, ls)] = n + 1
        out[label] = (shade(colour, n), ls if n == 0 else VARIANT_STYLES[n % len(VARIANT_STYLES)])
    return out


def is_reference_run(label: str) -> bool:
    """True for the known-parameter reference run of a figure (chapter 6): drawn grey, no estimates to compare."""
    return "true theta" in label


def shade(colour: str, n: int) -> tuple[float, ...]:
    """The law's colour for its n-th run in one figure: itself, then darker, then lighter (same hue)."""
    from matplotlib.colors import to_rgb

    rgb = to_rgb(colour)
    if n == 0:
        return rgb
    mix, target = ((0.45, 0.0) if n % 2 else (0.5, 1.0))
    return tuple((1 - mix) * c + mix * target for c in rgb)


def wrap(title: str, fig) -> str:
    """``title`` wrapped to the width of ``fig`` (about 1 character per 0.075 inch at 9 pt)."""
    width = max(30, int(fig.get_figwidth() / 0.075))
    return "\n".join(textwrap.wrap(title, width))


def legend_outside(ax, fontsize: float = 7) -> None:
    """The axis's legend to the right of its data (never over a curve)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0, frameon=False)


def finish(fig, path, title: str | None = None) -> None:
    """Wrapped suptitle, a layout engine (constrained unless one is set), save to ``path`` (legends included), close.

    A PNG is drawn once: the layout runs here, at the file's resolution, and
    savefig then finds no layout engine (with one set, savefig draws the whole
    figure an extra time, rendering off, only to run it); the same pixels.
    zlib level 1 (PIL's default is 6) writes the same pixels in about half the
    time, in a file of about the same size.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    from dualopt.atomic import save_figure

    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")
    if title:
        fig.suptitle(wrap(title, fig), fontsize=9)
    kwargs: dict[str, Any] = {}
    if str(path).lower().endswith(".png"):
        dpi = matplotlib.rcParams["savefig.dpi"]
        if dpi != "figure":
            fig.set_dpi(dpi)
        fig.get_layout_engine().execute(fig)
        fig.set_layout_engine(None)  # laid out: savefig draws once
        kwargs["pil_kwargs"] = {"compress_level": 1}
    save_figure(fig, path, **kwargs)  # atomic; constrained layout keeps the outside legends in the figure
    plt.close(fig)
