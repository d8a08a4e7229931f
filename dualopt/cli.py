"""The ``dualopt`` command line.

Subcommands ``list`` and ``simulate`` live here; other modules add theirs
(``reproduce``, ``crosscheck``, ``bench``, ``sweep``) through a
``register_cli(subparsers)`` function, listed in ``SUBCOMMAND_MODULES``.
Bad input prints one line on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import TYPE_CHECKING, Any, Callable, NoReturn

from dualopt.errors import ConfigError
from dualopt.extras import MissingDependency

if TYPE_CHECKING:
    from dualopt.simulate import RunConfig

SUBCOMMAND_MODULES = [
    "dualopt.reproduce",
    "dualopt.crosscheck",
    "dualopt.bench",
    "dualopt.sweep",
    "dualopt.engine_cache",
]


class UsageError(Exception):
    """A command-line usage error (exit 2)."""


class _HelpFormatter(argparse.HelpFormatter):
    """Help that shows every option's default (argparse shows them only when asked per option)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (action.option_strings and "%(default)" not in text and action.default is not None
                and action.default is not argparse.SUPPRESS and action.default is not False
                and action.nargs != 0):
            text += " (default: %(default)s)"
        return text


class _StoreOnce(argparse._StoreAction):
    """``store``, but an option given twice with different values is an error, not "the last one wins"."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        given = namespace.__dict__.setdefault("_given_options", {})
        if self.dest in given and given[self.dest] != values:
            raise UsageError(f"{option_string}: given twice with different values "
                             f"({given[self.dest]!r} and {values!r}); give it once")
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, no usage dump
        raise UsageError(message)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        if "action" not in kwargs and args and str(args[0]).startswith("-"):
            kwargs["action"] = _StoreOnce
        return super().add_argument(*args, **kwargs)


def _key_values(items: list[str] | None, flag: str, factory: Callable[..., Any] | None = None) -> dict:
    """``KEY=VALUE`` items as options, each value typed by ``factory``'s declaration of KEY."""
    from dualopt.options import declared_options, parse_option

    declared = declared_options(factory) if factory is not None else {}
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(flag, f"expected KEY=VALUE, got {item!r}")
        key = key.replace("-", "_")
        value = parse_option(val, declared.get(key), f"{flag} {key}")
        if key in out and out[key] != value:
            raise ConfigError(f"{flag} {key}", f"given twice with different values ({out[key]!r} and {value!r})")
        out[key] = value
    return out


def _one_value(options: dict, key: str, value: Any, flag: str) -> None:
    """Put ``--flag``'s value into ``options[key]``; the same setting given both ways must agree."""
    if value is None:
        return
    if key in options and options[key] != value:
        raise ConfigError(flag, f"{flag} {value!r} and --opt {key}={options[key]!r} disagree; give it once")
    options[key] = value


def _number_list(text: str | None, field: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(field, f"expected comma-separated numbers, got {text!r}") from None


def add_run_options(p: argparse.ArgumentParser) -> None:
    """Options shared by every command that runs a closed loop (simulate, crosscheck)."""
    import dualopt.controllers  # noqa: F401 - dualopt.weights imports from it (a cycle when weights comes first)
    from dualopt.weights import SCHEDULES

    p.add_argument("--plant", default=None,
                   help="catalogue plant (see `dualopt list plants`) or a plant spec file FILE.toml / FILE.json "
                        "(default: eq3.37)")
    p.add_argument("--plant-a", default=None, metavar="A1,A2,...",
                   help="inline plant: y(k) = a1 y(k-1) + ... (with --plant-b)")
    p.add_argument("--plant-b", default=None, metavar="B1,B2,...", help="inline plant: ... + b1 u(k-1) + ...")
    p.add_argument("--estimator", default="projection", help="estimator name")
    p.add_argument("--controller", default="str", help="controller name")
    p.add_argument("--alpha", type=float, default=None,
                   help="input weight alpha (the gain of the schedule; the controller's default when unset)")
    p.add_argument("--lam", type=float, default=None, help="identification weight lambda (as --alpha)")
    p.add_argument("--schedule", choices=SCHEDULES, default=None,
                   help="weight schedule of the dual laws (`dualopt list schedules`; the law's default when unset)")
    p.add_argument("--steps", type=int, default=400, help="number of steps N")
    p.add_argument("--theta0", default=None, help="initial estimate, comma separated [a1..an,b1..bm]")
    p.add_argument("--P0", type=float, default=None, help="least-squares P(0) = P0 * I")
    p.add_argument("--known", default=None, metavar="NAME,...",
                   help="parameters known a priori, held at their --theta0 values, e.g. a1 (layout [a1..an,b1..bm])")
    p.add_argument("--reference", default="square-wave",
                   help="NAME[:ARGS] (`dualopt list references`), e.g. constant:2.5, sine:period=40; "
                        "or FILE.toml / .json / .csv")
    p.add_argument("--noise-std", type=float, default=0.0, help="std of the plant's equation noise")
    p.add_argument("--seed", type=int, default=0, help="seed of the plant noise")
    p.add_argument("--u-max", type=float, default=None, help="input bound |u| <= u_max (laws that support it)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="controller option, typed as the controller declares it (repeatable; "
                        "`dualopt list options CONTROLLER`)")
    p.add_argument("--est-opt", action="append", metavar="KEY=VALUE", help="estimator option (repeatable)")
    add_engine_option(p)


def add_engine_option(p: argparse.ArgumentParser) -> None:
    """``--engine``: which closed-loop engine runs (simulate, crosscheck, reproduce, sweep)."""
    from dualopt.simulate import ENGINES

    p.add_argument("--engine", choices=ENGINES, default="auto",
                   help="closed loop: numpy (the reference), compiled (numba; an error where unsupported) or "
                        "auto (compiled where supported)")


def plant_from_args(args: argparse.Namespace) -> Any:
    """The ``plant`` field of the run: a name or spec file (``--plant``) or ``--plant-a/--plant-b``."""
    if args.plant_a is None and args.plant_b is None:
        return args.plant or "eq3.37"
    if args.plant is not None:
        raise ConfigError("--plant-a", "give either --plant or --plant-a/--plant-b, not both")
    if args.plant_a is None or args.plant_b is None:
        raise ConfigError("--plant-b" if args.plant_b is None else "--plant-a",
                          "an inline plant needs both --plant-a and --plant-b")
    return {"a": _number_list(args.plant_a, "--plant-a"), "b": _number_list(args.plant_b, "--plant-b")}


def run_config_from_args(args: argparse.Namespace) -> RunConfig:
    """RunConfig from the options of :func:`add_run_options`."""
    from dualopt.registry import CONTROLLERS, ESTIMATORS, lookup
    from dualopt.simulate import RunConfig

    copts = _key_values(args.opt, "--opt", lookup(CONTROLLERS, args.controller, "--controller"))
    if args.u_max is not None and not args.u_max > 0:
        raise ConfigError("--u-max", f"must be > 0, got {args.u_max}")
    _one_value(copts, "schedule", args.schedule, "--schedule")
    _one_value(copts, "u_max", args.u_max, "--u-max")
    _one_value(copts, "alpha", args.alpha, "--alpha")
    _one_value(copts, "lam", args.lam, "--lam")
    alpha, lam = copts.pop("alpha", None), copts.pop("lam", None)
    if args.steps < 1:
        raise ConfigError("--steps", f"must be >= 1, got {args.steps}")
    return RunConfig(
        plant=plant_from_args(args), estimator=args.estimator, controller=args.controller, steps=args.steps,
        alpha=alpha, lam=lam, controller_options=copts,
        estimator_options=_key_values(args.est_opt, "--est-opt", lookup(ESTIMATORS, args.estimator, "--estimator")),
        theta0=_number_list(args.theta0, "--theta0"), P0=args.P0, known=args.known, reference=args.reference,
        noise_std=args.noise_std, seed=args.seed, engine=args.engine,
    )


def _natural_key(name: str) -> list[tuple[int, int, str]]:
    """Sort ``fig3.3`` before ``fig3.10`` (numbers compared as numbers)."""
    import re

    return [(0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name)]


#: One line per weight schedule of :mod:`dualopt.weights` (whose docstring has the formulas).
SCHEDULE_CAPTIONS = {
    "constant": "alpha, lam as given (sections 3.5, 5.5)",
    "4.6": "alpha = k1 |e(k-1)|, lam = k2 |e(k-1)| (4.6); k1 = alpha, k2 = lam",
    "4.28": "alias of 4.6 (4.28)",
    "6.21": "alpha = rho |e(k-1)| (u_c^2 + z'z + 1)^-2, lam = beta |e(k-1)| (6.21); rho = alpha, beta = lam",
    "6.37": "alpha = rho |e(k-1)| (1 + z'z)^-2, lam = K |e(k-1)| ((6.37) read with (6.21)); rho = alpha, K = lam",
}

LIST_SECTIONS = ("plants", "estimators", "controllers", "experiments", "references", "schedules", "options")


def _first_line(obj: Any) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip().splitlines()
    return getattr(obj, "caption", None) or (doc[0] if doc else "")


def _list_options(name: str | None) -> int:
    from dualopt import registry
    from dualopt.options import describe_options

    if not name:
        raise ConfigError("list options", "name a controller or estimator: dualopt list options CONTROLLER")
    registry.load_all()
    for kind, table in (("controller", registry.CONTROLLERS), ("estimator", registry.ESTIMATORS),
                        ("plant", registry.PLANTS)):
        if name in table:
            print(f"options of {kind} {name} (--opt KEY=VALUE / {kind}_options):" if kind != "plant"
                  else f"options of plant {name} (plant_options):")
            for opt, typ, default in describe_options(table[name]):
                print(f"  {opt:16s} {typ:18s} {default}")
            return 0
    known = sorted(set(registry.CONTROLLERS) | set(registry.ESTIMATORS) | set(registry.PLANTS))
    raise ConfigError("list options", f"unknown name {name!r}; known: {', '.join(known)}")


def cmd_list(args: argparse.Namespace) -> int:
    """``dualopt list [SECTION [NAME]]``: what exists, one line each."""
    from dualopt import registry

    if args.what == "options":
        return _list_options(args.name)
    if args.name:
        raise ConfigError("list", f"only `list options NAME` takes a name, got {args.name!r}")
    registry.load_all()
    from dualopt import references

    sections = {
        "plants": {k: _first_line(v) for k, v in registry.PLANTS.items()},
        "estimators": {k: _first_line(v) for k, v in registry.ESTIMATORS.items()},
        "controllers": {k: _first_line(v) for k, v in registry.CONTROLLERS.items()},
        "experiments": {k: _first_line(v) for k, v in registry.EXPERIMENTS.items()},
        "references": {k: f"{_first_line(v)}  options: " + (", ".join(
            f"{o}={d!r}" for o, d in references.reference_options(k).items()) or "none")
            for k, v in references.REFERENCES.items()},
        "schedules": SCHEDULE_CAPTIONS,
    }
    for title, table in sections.items():
        if args.what and args.what != title:
            continue
        print(f"{title}:")
        names = table if title in ("references", "schedules") else sorted(table, key=_natural_key)
        for name in names:
            print(f"  {name:24s} {table[name]}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """``dualopt simulate``: run one closed loop, print its metrics, write ``--out`` / ``--plot``."""
    from dualopt.atomic import check_distinct, check_output, json_text
    from dualopt.simulate import run_config

    if args.out is not None:
        check_output(args.out, "--out")
    if args.plot is not None:
        check_output(args.plot, "--plot", plot=True)
    check_distinct({"--out": args.out, "--plot": args.plot})
    rc = run_config_from_args(args)
    if args.out:  # the loop checks its arrays itself; the JSON text of the result comes on top
        from dualopt.resources import check_loop_memory

        check_loop_memory(rc.steps, rc.runs, rc.build()[0].p, json_out=True)
    from dualopt.resources import check_loop_time

    check_loop_time(rc)  # long runs: measured on a pilot, printed, refused past --max-time
    batch = run_config(rc)
    res = batch.run(0)
    if args.out:
        res.to_json(args.out)
    if args.plot:
        res.plot(args.plot, title=f"{rc.controller} on {rc.plant} ({rc.estimator})", label=rc.controller)
    m = res.metrics
    print(json_text({k: m[k] for k in ("steps", "sum_sq_tracking_error", "final_param_error", "max_abs_u",
                                       "events", "stopped")}))
    return 0


def build_parser(own_only: bool = False) -> argparse.ArgumentParser:
    """The ``dualopt`` parser: ``list``, ``simulate`` and the subcommands of ``SUBCOMMAND_MODULES``.

    ``own_only``: ``list`` and ``simulate`` only, without importing ``SUBCOMMAND_MODULES`` (what
    :func:`main` builds when one of those two runs: a fresh ``dualopt simulate`` imports no sweep,
    reproduce, crosscheck or bench code).
    """
    from dualopt import __version__

    parser = _Parser(prog="dualopt", description="Dual adaptive control (He, 1989): simulate, reproduce, check.")
    parser.add_argument("--version", action="version", version=f"dualopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p_list = sub.add_parser("list", help="list plants, estimators, controllers, experiments, references, "
                                         "schedules, or the options of one law")
    p_list.add_argument("what", nargs="?", choices=LIST_SECTIONS, help="one section only")
    p_list.add_argument("name", nargs="?", help="with `options`: the controller (or estimator, plant)")
    p_list.set_defaults(func=cmd_list)
    p_sim = sub.add_parser("simulate", help="run one closed loop and write its result as JSON")
    add_run_options(p_sim)
    p_sim.add_argument("--out", help="result JSON path")
    p_sim.add_argument("--plot", help="figure PNG path")
    p_sim.set_defaults(func=cmd_simulate)
    for mod in [] if own_only else SUBCOMMAND_MODULES:
        importlib.import_module(mod).register_cli(sub)
    for p in sub.choices.values():
        p.add_argument("--max-memory", default=None, metavar="SIZE",
                       help="refuse work estimated to need more memory (e.g. 8G, 75%%; default: half of physical "
                            "memory, or DUALOPT_MAX_MEMORY)")
        p.add_argument("--max-time", default=None, metavar="DURATION",
                       help="refuse a run or sweep whose time, measured on a short pilot, is estimated over "
                            "DURATION (e.g. 90s, 15m, 2h; default: no limit, or DUALOPT_MAX_TIME)")
    return parser


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line: a refusal is one line on stderr even when a library's message
    (dask's, numpy's) spans several."""
    return " ".join(part.strip() for part in str(exc).splitlines() if part.strip())


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); bad input prints one line and returns 2."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:  # the first word that is no option names the command (the top-level options take no value)
        command = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(own_only=command in ("list", "simulate"))
        args = parser.parse_args(argv)
        from dualopt.resources import max_memory, max_time
        from dualopt.simulate import engine_default

        # reproduce and sweep workers inherit the engine (environment); memory bounds as --max-memory says
        with max_memory(args.max_memory), max_time(args.max_time), engine_default(getattr(args, "engine", None)):
            return int(args.func(args) or 0)
    # MissingDependency names the pip install; OSError: an --out / --plot path that cannot be written,
    # a file that cannot be read
    except (UsageError, ConfigError, MissingDependency, OSError) as exc:
        print(f"dualopt: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dualopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
