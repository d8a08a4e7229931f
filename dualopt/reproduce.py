"""``dualopt reproduce``: run registered experiments, write ID.json, the figures and REPORT.md.

Usage::

    dualopt reproduce fig3.8 fig5.1 --out results
    dualopt reproduce --all --out results
    dualopt reproduce --all --no-sensitivity --format pdf --dpi 300
    dualopt reproduce --extensions --out results/extensions

``--all`` runs the thesis's figures and tables (ids ``figN.M``) only;
``--extensions`` runs the registered research extensions of section 8.2
(ids ``ext-...``, see :mod:`dualopt.experiments.extensions`: multistep
horizons, and a 200-seed Monte Carlo that takes a quarter of an hour or more
on two cores); explicit ids run any registered experiment.

Each thesis experiment, and each extension with ranges, runs at its defaults
and then over every assumption's range (one at a time, the full grid for at
most three assumptions; skip with ``--no-sensitivity``; the multistep-horizon
extensions' sweeps take several minutes each, the Monte Carlo holds its
assumptions and says why). Experiments that show the same runs (Figs. 6.5/6.6,
5.1/5.2, 7.2a/7.2b/7.3, ...) run in one worker with one
:class:`~dualopt.experiments.base.RunPool`, so each run is simulated once per
reproduce. Each experiment writes ``ID.json`` (series of every run,
configuration, metrics, verdict with margins and sensitivity, assumptions)
and ``ID.png`` (or ``--format svg|pdf``); ``REPORT.md`` is then rebuilt from
every ``ID.json`` in the folder, so reproducing a subset keeps the others in
the report. The terminal gets a short summary. ``--jobs N`` runs the groups
in N worker processes (default: up to 2).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from dualopt.errors import ConfigError


def _run_group(exp_ids: list[str], out: str, sensitivity: bool, fmt: str, dpi: int) -> list[dict]:
    """Run, sweep and write the experiments of one group with one shared RunPool (worker entry point).

    Returns one light summary per experiment (``id``, final verdict, seconds, runs simulated).
    """
    from dualopt.experiments.base import RunPool, write_outcome
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    pool = RunPool()
    out_rows = []
    for exp_id in exp_ids:
        t0 = time.perf_counter()
        exp = EXPERIMENTS[exp_id]
        outcome = exp.run(pool)
        swept = exp_id.startswith("fig") or bool(exp.sweep_points())  # thesis figures, and extensions with ranges
        if sensitivity and swept and outcome.verdict.status != "not checkable":
            outcome.sensitivity = exp.sensitivity(pool, outcome)
        outcome.elapsed_s = time.perf_counter() - t0
        write_outcome(outcome, out, fmt=fmt, dpi=dpi)
        out_rows.append({"id": exp_id, "verdict": outcome.final(), "elapsed_s": outcome.elapsed_s})
    if out_rows:
        out_rows[-1]["pool"] = {"requested": pool.requested, "simulated": pool.simulated}
    return out_rows


def share_groups(ids: list[str]) -> list[list[str]]:
    """The ids grouped so that experiments whose default runs overlap are in one group (thesis order kept)."""
    import json

    from dualopt.registry import EXPERIMENTS

    parent = {i: i for i in ids}

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[str, str] = {}
    for i in ids:
        exp = EXPERIMENTS[i]
        if exp.build is None or exp.missing():
            continue
        for cfg in exp.build(exp.resolve()).values():
            key = json.dumps(cfg, sort_keys=True, default=str)
            if key in owner:
                parent[find(i)] = find(owner[key])
            else:
                owner[key] = i
    groups: dict[str, list[str]] = {}
    for i in ids:
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def reproduce(ids: list[str], out, jobs: int = 1, progress: bool = False, sensitivity: bool = True,
              fmt: str = "png", dpi: int = 100) -> list[dict]:
    """Run the experiments ``ids``, write their files and (re)write ``REPORT.md`` in ``out``.

    Parameters
    ----------
    ids : list of str
        Experiment ids (see ``dualopt list experiments``).
    out : path
        Output folder (created).
    jobs : int
        Worker processes (1 = in this process).
    progress : bool
        Show a tqdm progress bar on stderr.
    sensitivity : bool
        Sweep every assumption's range (thesis figures).
    fmt, dpi
        Figure format (png, svg, pdf) and resolution.

    Returns
    -------
    list of dict, one per id in the order of ``ids``: ``id``, ``verdict`` (final), ``elapsed_s``.
    """
    from dualopt.experiments import figstyle
    from dualopt.experiments.base import write_report
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    unknown = [i for i in ids if i not in EXPERIMENTS]
    if unknown:
        raise ConfigError("id", f"unknown experiment(s) {', '.join(unknown)}; known: {', '.join(sorted(EXPERIMENTS))}")
    figstyle.check_output(fmt, dpi, ("--format", "--dpi"))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = share_groups(ids)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(ids), desc="reproduce", unit="exp", file=sys.stderr, leave=False)
    rows: dict[str, dict] = {}
    args = (str(out), sensitivity, fmt, dpi)
    if jobs > 1 and len(groups) > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # the costliest groups first, so the workers finish together
        order = sorted(groups, key=lambda g: -sum(_COST.get(i, 1.0) for i in g))
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_run_group, g, *args) for g in order]
            for fut in as_completed(futs):
                for row in fut.result():
                    rows[row["id"]] = row
                    if bar is not None:
                        bar.update(1)
    else:
        for g in groups:
            for row in _run_group(g, *args):
                rows[row["id"]] = row
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    write_report(out)
    return [rows[i] for i in ids]


# rough relative cost (seconds with the sensitivity sweep), to schedule the groups
_COST = {"fig3.5": 6.0, "fig3.3": 3.0, "fig3.4": 3.0, "fig3.11": 4.0, "fig6.5": 4.0, "fig6.6": 1.0, "fig5.1": 4.0,
         "fig6.3": 3.0, "fig3.8": 2.0, "fig3.13": 2.0}


def cmd_reproduce(args) -> int:
    """``dualopt reproduce``: run the experiments named (or ``--all`` / ``--extensions``) into ``--out``, print the summary table; returns the exit status."""
    from dualopt.experiments import extension_ids, ordered_ids
    from dualopt.experiments.base import summary_table

    ids = ordered_ids() if args.all else []
    ids += extension_ids() if getattr(args, "extensions", False) else []
    ids = list(dict.fromkeys(ids + list(args.ids)))
    if not ids:
        raise ConfigError("ids", "give experiment ids, --all or --extensions (see `dualopt list experiments`)")
    from dualopt.atomic import check_output

    check_output(args.out, "--out", folder=True)
    many = args.all or getattr(args, "extensions", False)
    jobs = args.jobs if args.jobs is not None else 2
    if jobs < 1:
        raise ConfigError("--jobs", f"must be >= 1, got {jobs}")
    t0 = time.perf_counter()
    kwargs: dict = {}
    if args.no_sensitivity:
        kwargs["sensitivity"] = False
    if args.format != "png" or args.dpi != 100:
        kwargs.update(fmt=args.format, dpi=args.dpi)
    rows = reproduce(ids, args.out, jobs=jobs, progress=many and not args.no_progress, **kwargs)
    elapsed = time.perf_counter() - t0
    if not rows:
        return 0
    # the rows carry each experiment's final verdict, as written to its ID.json: no second read of the files
    print(summary_table([{"id": r["id"], "verdict": r["verdict"]} for r in rows]))
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["verdict"]["status"]] = counts.get(r["verdict"]["status"], 0) + 1
    summary = ", ".join(f"{v} {k}" for k, v in counts.items())
    pools = [r["pool"] for r in rows if "pool" in r]
    runs = (f"; {sum(p['requested'] for p in pools)} run requests served by {sum(p['simulated'] for p in pools)} "
            "simulations (shared and batched)") if pools else ""
    print(f"\n{len(rows)} experiments in {elapsed:.1f} s ({summary}{runs}); report: {Path(args.out) / 'REPORT.md'}")
    return 0


def register_cli(subparsers) -> None:
    """Add the ``reproduce`` subcommand to the ``dualopt`` parser."""
    p = subparsers.add_parser("reproduce", help="reproduce thesis figures/tables: ID.json, figures, REPORT.md",
                              description="Run registered experiments: --all = the thesis's figures and tables, "
                                          "--extensions = the research extensions (section 8.2), or explicit ids.")
    p.add_argument("ids", nargs="*", metavar="ID", help="experiment ids, e.g. fig3.8 (see `dualopt list experiments`)")
    p.add_argument("--all", action="store_true",
                   help="every thesis figure/table (ids figN.M); not the research extensions")
    p.add_argument("--extensions", action="store_true",
                   help="the research extensions of section 8.2 (ids ext-...; the Monte Carlo takes minutes)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default 2)")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="run at the defaults only (no sweep of the assumptions' ranges)")
    p.add_argument("--format", default="png", choices=["png", "svg", "pdf"], help="figure format (default png)")
    p.add_argument("--dpi", type=int, default=100, help="figure resolution in dots per inch (default 100)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from dualopt.cli import add_engine_option

    add_engine_option(p)
    p.set_defaults(func=cmd_reproduce)
