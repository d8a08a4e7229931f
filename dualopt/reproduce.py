"""``dualopt reproduce``: run registered experiments, write ID.json, ID.png and REPORT.md.

Usage::

    dualopt reproduce fig3.8 fig5.1 --out results
    dualopt reproduce --all --out results
    dualopt reproduce --extensions --out results/extensions

``--all`` runs the thesis's figures and tables (ids ``figN.M``) only;
``--extensions`` runs the registered research extensions of section 8.2
(ids ``ext-...``, see :mod:`dualopt.experiments.extensions`: multistep
horizons, and a 200-seed Monte Carlo that takes a quarter of an hour or more
on two cores); explicit ids run any registered experiment. Each experiment writes ``ID.json`` (the series of every run, the
configuration, metrics and the claim verdict) and ``ID.png``; the run ends
with ``REPORT.md`` in the output folder and the report table on stdout. A
progress bar (tqdm, on stderr) accompanies ``--all``. ``--jobs N`` runs the
experiments in N worker processes (default: 1 for a few ids, up to 2 for
``--all``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from dualopt.errors import ConfigError


def _run_one(exp_id: str, out: str, light: bool = False):
    """Run and write one experiment (worker entry point).

    Returns the Outcome, or with ``light`` (worker processes: an Experiment
    holds closures and does not pickle) the tuple ``(id, params, data,
    verdict, elapsed)`` that the report needs.
    """
    from dualopt.experiments.base import write_outcome
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    outcome = EXPERIMENTS[exp_id].run()
    write_outcome(outcome, out)
    if light:
        return exp_id, outcome.params, outcome.data, outcome.verdict, outcome.elapsed_s
    return outcome


def reproduce(ids: list[str], out, jobs: int = 1, progress: bool = False) -> list:
    """Run the experiments ``ids`` and write their files and ``REPORT.md`` into ``out``.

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

    Returns
    -------
    list of Outcome, in the order of ``ids``.
    """
    from dualopt.experiments.base import write_report
    from dualopt.registry import EXPERIMENTS, load_all

    load_all()
    unknown = [i for i in ids if i not in EXPERIMENTS]
    if unknown:
        raise ConfigError("id", f"unknown experiment(s) {', '.join(unknown)}; known: {', '.join(sorted(EXPERIMENTS))}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(ids), desc="reproduce", unit="exp", file=sys.stderr, leave=False)
    outcomes: dict[str, object] = {}
    if jobs > 1 and len(ids) > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # the slowest experiments first, so the two workers finish together
        order = sorted(ids, key=lambda i: -_COST.get(i, 1.0))
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(_run_one, i, str(out), True): i for i in order}
            for fut in as_completed(futs):
                outcomes[futs[fut]] = _rebuild(*fut.result())
                if bar is not None:
                    bar.update(1)
    else:
        for i in ids:
            outcomes[i] = _run_one(i, str(out))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    ordered = [outcomes[i] for i in ids]
    write_report(ordered, out)
    return ordered


def _rebuild(exp_id, params, data, verdict, elapsed):
    """An Outcome (without the run series, which are in ID.json) from a worker's light result."""
    from dualopt.experiments.base import Outcome
    from dualopt.registry import EXPERIMENTS

    return Outcome(EXPERIMENTS[exp_id], params, {}, {}, data, verdict, elapsed)


# rough relative cost, to schedule the parallel run
_COST = {"fig3.5": 3.0, "fig3.11": 2.0, "fig6.5": 2.0, "fig6.6": 2.0, "fig5.1": 1.5, "fig5.2": 1.5}


def cmd_reproduce(args) -> int:
    from dualopt.experiments import extension_ids, ordered_ids
    from dualopt.experiments.base import report_table

    ids = ordered_ids() if args.all else []
    ids += extension_ids() if getattr(args, "extensions", False) else []
    ids = list(dict.fromkeys(ids + list(args.ids)))
    if not ids:
        raise ConfigError("ids", "give experiment ids, --all or --extensions (see `dualopt list experiments`)")
    many = args.all or getattr(args, "extensions", False)
    jobs = args.jobs if args.jobs is not None else (min(2, len(ids)) if many else 1)
    if jobs < 1:
        raise ConfigError("--jobs", f"must be >= 1, got {jobs}")
    t0 = time.perf_counter()
    outcomes = reproduce(ids, args.out, jobs=jobs, progress=many and not args.no_progress)
    elapsed = time.perf_counter() - t0
    print(report_table(outcomes))
    counts = {}
    for o in outcomes:
        counts[o.verdict.status] = counts.get(o.verdict.status, 0) + 1
    summary = ", ".join(f"{v} {k}" for k, v in counts.items())
    print(f"\n{len(outcomes)} experiments in {elapsed:.1f} s ({summary}); report: "
          f"{Path(args.out) / 'REPORT.md'}")
    return 0


def register_cli(subparsers) -> None:
    """Add the ``reproduce`` subcommand to the ``dualopt`` parser."""
    p = subparsers.add_parser("reproduce", help="reproduce thesis figures/tables: ID.json, ID.png, REPORT.md",
                              description="Run registered experiments: --all = the thesis's figures and tables, "
                                          "--extensions = the research extensions (section 8.2), or explicit ids.")
    p.add_argument("ids", nargs="*", metavar="ID", help="experiment ids, e.g. fig3.8 (see `dualopt list experiments`)")
    p.add_argument("--all", action="store_true",
                   help="every thesis figure/table (ids figN.M); not the research extensions")
    p.add_argument("--extensions", action="store_true",
                   help="the research extensions of section 8.2 (ids ext-...; the Monte Carlo takes minutes)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default 2 with --all, else 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)
