"""``dualopt.result._jsonable``: arrays converted in one pass write the same JSON as element by element."""

import json

import numpy as np
import pytest

from dualopt import result
from dualopt.simulate import run_config


def _as_lists(obj):
    """``obj`` with every array replaced by its ``tolist()``: what ``_jsonable`` then converts element by element."""
    if isinstance(obj, dict):
        return {k: _as_lists(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_as_lists(v) for v in obj]
    return obj.tolist() if isinstance(obj, np.ndarray) else obj


@pytest.mark.parametrize("a", [
    [1.5, 2, float("nan"), float("inf"), -float("inf"), True, None, np.float64(3.0), (1.0, 2.0)], [1.5, -0.0, 7],
    (0.5, 1), [], [1.0, float("inf")], [float("nan"), 2], [-float("inf")],
    np.array([1.5, np.nan, np.inf, -np.inf, -0.0, 5e-324, 1.7976931348623157e308]),
    np.array([[np.nan, 1.0], [2.0, -np.inf]], dtype=np.float32), np.full((2, 3), np.nan), np.zeros((0, 3)),
    np.arange(6).reshape(2, 3), np.arange(3, dtype=np.uint64) * 2**62, np.array([True, False]), np.array(2.5),
    np.array(np.inf), np.array([1 + 2j]), np.array(["a", "b"]), np.array([1.0, None], dtype=object),
], ids=lambda a: f"{a.dtype}-{a.shape}" if isinstance(a, np.ndarray) else f"{type(a).__name__}-{len(a)}")
def test_an_array_converts_as_its_elements(a):
    """Arrays (one pass) as their elements; lists of finite Python numbers (kept as they are) as the others."""
    if isinstance(a, np.ndarray):
        assert json.dumps(result._jsonable(a)) == json.dumps(result._jsonable(a.tolist()))
    else:
        assert json.dumps(result._jsonable(a)) == json.dumps([result._jsonable(v) for v in a])


def test_a_result_writes_the_same_bytes(monkeypatch):
    """A real result (events included), with non-finite values in its series: ``to_json`` is byte-identical to
    the element-by-element conversion."""
    res = run_config({"plant": "eq3.37", "controller": "dual-taylor", "alpha": 0.1, "lam": 1.0, "steps": 300}).run(0)
    assert len(res.events) > 0
    u = res.series["u"].copy()
    u[[3, 4, 5]] = [np.nan, np.inf, -np.inf]
    res.series["u"] = u
    fast, fast_dict = res.to_json(), json.dumps(res.to_dict(), allow_nan=False)
    jsonable = result._jsonable
    monkeypatch.setattr(result, "_jsonable", lambda obj: jsonable(_as_lists(obj)))
    slow, slow_dict = res.to_json(), json.dumps(res.to_dict(), allow_nan=False)
    assert fast == slow and fast_dict == slow_dict
    assert '"inf"' in fast and '"-inf"' in fast and "null" in fast
