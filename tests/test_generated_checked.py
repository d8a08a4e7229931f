"""Bad input to the generated functions fails at the dualopt layer, naming the argument."""

import numpy as np
import pytest

from dualopt._generated import dual_projection
from dualopt.errors import ConfigError
from dualopt.generated import evaluate


def test_evaluate_equals_the_generated_function():
    args = dict(b1=np.array([1.0, 0.5]), free_err=np.array([-1.0, 2.0]), alpha=0.1, lam=1.0, M=np.array([2.0, 3.0]))
    np.testing.assert_array_equal(evaluate("dual_projection", "quintic", **args), dual_projection.quintic(**args))
    u_c, u_l = evaluate("dual_projection", "bounds", 1.0, -1.0, 0.1, 1.0, 2.0)
    assert float(u_c) == 1.0


@pytest.mark.parametrize("kwargs,field", [
    (dict(b1=np.nan, free_err=1.0, alpha=0.1, lam=1.0, M=2.0), "dual_projection.quintic.b1"),
    (dict(b1=1.0, free_err=[1.0, np.inf], alpha=0.1, lam=1.0, M=2.0), "dual_projection.quintic.free_err"),
    (dict(b1=1.0, free_err=1.0, alpha="x", lam=1.0, M=2.0), "dual_projection.quintic.alpha"),
    (dict(b1=[1.0, 2.0], free_err=[1.0, 2.0, 3.0], alpha=0.1, lam=1.0, M=2.0), "dual_projection.quintic"),
    (dict(b1=1.0, free_err=1.0, alpha=0.1, lam=1.0), "dual_projection.quintic"),
])
def test_bad_input_names_the_argument(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        evaluate("dual_projection", "quintic", **kwargs)
    assert exc.value.field == field


def test_unknown_topic_or_function():
    with pytest.raises(ConfigError, match="topic"):
        evaluate("nope", "cost")
    with pytest.raises(ConfigError, match="function"):
        evaluate("dual_ls", "nope")


def test_step_problem_from_dict_checks_its_parameters():
    from dualopt.problem import StepProblem

    good = {"law": "dual-projection", "cost": "dualopt._generated.dual_projection:cost",
            "dcost": "dualopt._generated.dual_projection:dcost", "d2cost": None,
            "param_names": ["b1", "free_err", "alpha", "lam", "M"],
            "params": {"b1": [1.0], "free_err": [-1.0], "alpha": [0.1], "lam": [1.0], "M": [2.0]},
            "quintic": [[1.1, -1.0, 4.4, -4.0, 3.4, -4.0]], "bounds": [[1.0], [0.0]]}
    assert StepProblem.from_dict(good).params["b1"].tolist() == [1.0]
    bad = {**good, "params": {**good["params"], "M": [float("nan")]}}
    with pytest.raises(ConfigError) as exc:
        StepProblem.from_dict(bad)
    assert exc.value.field == "problem.params.M"
    missing = {**good, "params": {k: v for k, v in good["params"].items() if k != "lam"}}
    with pytest.raises(ConfigError, match="missing"):
        StepProblem.from_dict(missing)
