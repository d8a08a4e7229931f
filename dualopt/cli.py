"""The ``dualopt`` command line.

Subcommands ``list`` and ``simulate`` live here; other modules add theirs
(``reproduce``, ``crosscheck``, ``bench``, ``sweep``) through a
``register_cli(subparsers)`` function, listed in ``SUBCOMMAND_MODULES``.
Bad input prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from dualopt.errors import ConfigError

SUBCOMMAND_MODULES = [
    "dualopt.reproduce",
    "dualopt.crosscheck",
    "dualopt.bench",
    "dualopt.sweep",
]


class UsageError(Exception):
    """A command-line usage error (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise UsageError(message)


def _parse_value(text: str):
    """Option values: JSON (numbers, lists, true/false, strings in quotes) or a bare string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _key_values(items, flag: str) -> dict:
    out = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(flag, f"expected KEY=VALUE, got {item!r}")
        out[key.replace("-", "_")] = _parse_value(val)
    return out


def _number_list(text: str | None, field: str):
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(field, f"expected comma-separated numbers, got {text!r}") from None


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Options shared by every command that runs a closed loop (simulate, crosscheck)."""
    p.add_argument("--plant", default="eq3.37", help="plant name (see `dualopt list`)")
    p.add_argument("--estimator", default="projection", help="estimator name")
    p.add_argument("--controller", default="str", help="controller name")
    p.add_argument("--alpha", type=_parse_value, default=None, help="input weight alpha (number or schedule name)")
    p.add_argument("--lam", type=_parse_value, default=None, help="identification weight lambda")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--theta0", default=None, help="initial estimate, comma separated [a1..an,b1..bm]")
    p.add_argument("--P0", type=float, default=None, help="least-squares P(0) = P0 * I")
    p.add_argument("--reference", default="square-wave", help="square-wave | pulse | zero | constant:VALUE")
    p.add_argument("--noise-std", type=float, default=0.0, help="std of the plant's equation noise")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--u-max", type=float, default=None, help="input bound |u| <= u_max (laws that support it)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="controller option (repeatable)")
    p.add_argument("--est-opt", action="append", metavar="KEY=VALUE", help="estimator option (repeatable)")


def run_config_from_args(args):
    """RunConfig from the options of :func:`add_run_options`."""
    from dualopt.simulate import RunConfig

    copts = _key_values(args.opt, "--opt")
    if args.u_max is not None:
        if not args.u_max > 0:
            raise ConfigError("--u-max", f"must be > 0, got {args.u_max}")
        copts["u_max"] = args.u_max
    if args.steps < 1:
        raise ConfigError("--steps", f"must be >= 1, got {args.steps}")
    return RunConfig(
        plant=args.plant, estimator=args.estimator, controller=args.controller, steps=args.steps,
        alpha=args.alpha, lam=args.lam, controller_options=copts,
        estimator_options=_key_values(args.est_opt, "--est-opt"),
        theta0=_number_list(args.theta0, "--theta0"), P0=args.P0, reference=args.reference,
        noise_std=args.noise_std, seed=args.seed,
    )


def _natural_key(name: str):
    """Sort ``fig3.3`` before ``fig3.10`` (numbers compared as numbers)."""
    import re

    return [(0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name)]


def cmd_list(args) -> int:
    from dualopt import registry

    registry.load_all()
    sections = {
        "plants": registry.PLANTS,
        "estimators": registry.ESTIMATORS,
        "controllers": registry.CONTROLLERS,
        "experiments": registry.EXPERIMENTS,
    }
    for title, table in sections.items():
        if args.what and args.what != title:
            continue
        print(f"{title}:")
        for name in sorted(table, key=_natural_key):
            doc = (getattr(table[name], "__doc__", None) or "").strip().splitlines()
            caption = getattr(table[name], "caption", None) or (doc[0] if doc else "")
            print(f"  {name:24s} {caption}")
    return 0


def cmd_simulate(args) -> int:
    from dualopt.simulate import run_config

    rc = run_config_from_args(args)
    batch = run_config(rc)
    res = batch.run(0)
    if args.out:
        res.to_json(args.out)
    if args.plot:
        res.plot(args.plot, title=f"{rc.controller} on {rc.plant} ({rc.estimator})", label=rc.controller)
    m = res.metrics
    print(json.dumps({k: m[k] for k in ("steps", "sum_sq_tracking_error", "final_param_error", "max_abs_u",
                                        "events", "stopped")}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dualopt", description="Dual adaptive control (He, 1989): simulate, reproduce, check.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p_list = sub.add_parser("list", help="list plants, estimators, controllers, experiments")
    p_list.add_argument("what", nargs="?", choices=["plants", "estimators", "controllers", "experiments"])
    p_list.set_defaults(func=cmd_list)
    p_sim = sub.add_parser("simulate", help="run one closed loop and write its result as JSON")
    add_run_options(p_sim)
    p_sim.add_argument("--out", help="result JSON path")
    p_sim.add_argument("--plot", help="figure PNG path")
    p_sim.set_defaults(func=cmd_simulate)
    for mod in SUBCOMMAND_MODULES:
        importlib.import_module(mod).register_cli(sub)
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, ConfigError) as exc:
        print(f"dualopt: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an --out / --plot path that cannot be written, a file that cannot be read
        print(f"dualopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dualopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
