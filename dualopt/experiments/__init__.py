"""One registered experiment per figure and table of He (1989), chapters 3-7, and the extensions.

Importing this package registers every experiment in
:data:`dualopt.registry.EXPERIMENTS`: one module per chapter (the thesis's
figures, ids ``figN.M``) and :mod:`dualopt.experiments.extensions` (the
research extensions of section 8.2, ids ``ext-...``). Run one with
``EXPERIMENTS["fig3.8"].run()`` or from the command line with
``dualopt reproduce fig3.8 --out results``; ``dualopt reproduce --all`` runs
the thesis's figures only, ``--extensions`` the extensions
(:func:`ordered_ids`, :func:`extension_ids`).
"""

from dualopt.experiments import ch3, ch4, ch5, ch6, ch7, extensions  # noqa: F401  (register the experiments)
from dualopt.experiments import ext_optimal  # noqa: F401  (ext-optimal-integrator, issue 19)
from dualopt.experiments.base import (  # noqa: F401
    Check,
    Experiment,
    Outcome,
    RunPool,
    Verdict,
    write_outcome,
    write_report,
)


def ordered_ids(thesis_only: bool = True) -> list[str]:
    """Registered experiment ids in thesis order (chapter, figure number, suffix).

    ``thesis_only`` keeps the thesis's figures and tables (``figN.M``), the
    set of ``dualopt reproduce --all``; other registered entries (e.g.
    research extensions) are listed after them when it is False.
    """
    from dualopt.experiments.base import _order_key as key
    from dualopt.registry import EXPERIMENTS

    ids = sorted(EXPERIMENTS, key=key)
    return [i for i in ids if key(i)[0] != 99] if thesis_only else ids


def extension_ids() -> list[str]:
    """Registered experiments that are not thesis figures (``dualopt reproduce --extensions``), sorted."""
    thesis = set(ordered_ids())
    return [i for i in ordered_ids(thesis_only=False) if i not in thesis]
