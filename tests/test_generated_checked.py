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
