"""Shared test settings.

With ``CI=true`` (``.ci/run`` exports it) a test that would be *skipped* because
something the ``test`` extra installs is missing -- an optional dependency
(numba, casadi, dask, pandas, ...), gcc, a controller that does not import, or
the thesis at ``../shared/thesis.md`` -- fails instead: in CI such a skip
would hide that a whole part of the suite did not run.  Locally the skip stays
a skip.  Other skips (a test that does not apply to a parameter) are unaffected.
"""

import os
import re

import matplotlib
import pytest

matplotlib.use("Agg")

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", deadline=None, derandomize=True, max_examples=60)
settings.register_profile("dev", deadline=None, max_examples=60)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

#: skip reasons that mean "a dependency or file CI provides is missing"
MISSING = re.compile(r"could not import|no module named|not installed|not found|not available|thesis", re.I)


def strict_ci(env=None) -> bool:
    """True when CI skips of missing dependencies must fail (``CI`` set to true/1/yes)."""
    return (env if env is not None else os.environ).get("CI", "").strip().lower() in ("1", "true", "yes")


def must_fail(reason: str, env=None) -> bool:
    """Whether a skip with this reason fails the run under :func:`strict_ci`."""
    return strict_ci(env) and bool(MISSING.search(reason or ""))


def _skip_reason(rep) -> str:
    lr = rep.longrepr
    return lr[2] if isinstance(lr, tuple) and len(lr) == 3 else str(lr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if rep.skipped and not hasattr(rep, "wasxfail"):
        reason = _skip_reason(rep)
        if must_fail(reason):
            rep.outcome = "failed"
            rep.longrepr = f"CI=true: a skip that hides a missing dependency or file fails here: {reason}"


@pytest.fixture(scope="session")
def derived_files():
    """``derive.build.generate()`` of this checkout, derived once per test process (read-only).

    A derivation costs 4-14 s of CPU; the tests that only read it share this one. Tests that
    check the derivation itself (determinism, cache clearing) still derive again.
    """
    from types import MappingProxyType

    from derive import build

    return MappingProxyType(build.generate())


@pytest.fixture
def committed_copy(tmp_path, derived_files):
    """``tmp_path`` holding a copy of every committed file the derivation produces (what ``--check`` reads)."""
    import shutil

    from derive import build

    for rel in derived_files:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(build.ROOT / rel, tmp_path / rel)
    return tmp_path


#: Test files that derive with sympy (derive_all, the golden vectors, the ledger's checks). One worker runs them
#: all (``--dist loadgroup`` in pyproject's addopts), so each derivation and its per-process caches -- a few
#: seconds to ~10 s of CPU each -- are computed once instead of once per worker.
DERIVE_GROUP = frozenset({"test_derive.py", "test_generated.py", "test_generated_c.py", "test_generated_kernels.py",
                          "test_golden.py", "test_golden_versions.py", "test_ledger.py", "test_ledger_atomic.py",
                          "test_ledger_breaks.py"})

#: Test files whose module-scoped fixture is dear: test_docs's Sphinx build of the site (~40-80 s of CPU) and
#: test_experiments's ``reproduce --all`` (~25 s). Each file's tests share one worker, so the fixture runs once;
#: spread by ``load`` both workers built it (measured in one gate run: the site twice, 83 s and 82 s of setup).
ONE_WORKER_FILES = frozenset({"test_docs.py", "test_experiments.py"})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in DERIVE_GROUP:
            item.add_marker(pytest.mark.xdist_group("derive"))
        elif item.path.name in ONE_WORKER_FILES:
            item.add_marker(pytest.mark.xdist_group(item.path.stem))
