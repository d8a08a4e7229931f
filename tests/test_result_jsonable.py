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


def test_nonfinite_floats_have_one_mapping():
    """NaN -> null, +-inf -> "inf"/"-inf": the scalar rule and the array path both write ``_nonfinite``'s values."""
    assert [result._nonfinite(x) for x in (float("nan"), float("inf"), -float("inf"))] == [None, "inf", "-inf"]
    values = [float("nan"), float("inf"), -float("inf"), 1.0]
    assert [result._jsonable(x) for x in values] == [None, "inf", "-inf", 1.0]
    assert result._jsonable(np.array(values)) == [None, "inf", "-inf", 1.0]
    assert result._from_jsonable(result._jsonable(np.array(values)))[1:] == values[1:]


LAYOUT_CASES = [
    {}, [], {"a": []}, [[], []], [[1, "x], [y"], [2]], {"b": [{"c": 1}, [1, [2]]], "a": (1, 2)},
    [[1.5, None, "inf"]], 3, "q", {"s": [1.0, -0.0, 5e-324, True, None, "-inf"], "rows": [[1, 2], [3, 4.5]]},
    {"deep": {"er": {"list": [[[1]], []]}}}, {1: "int key"},
]


@pytest.mark.parametrize("obj", LAYOUT_CASES, ids=range(len(LAYOUT_CASES)))
@pytest.mark.parametrize("kw", [{"indent": 1}, {"indent": 2, "sort_keys": True}, {"indent": "\t"}, {}])
def test_json_text_layout_holds_the_same_values(obj, kw):
    """The indented layout (json's C encoder per line) reads back as json.dumps' own text does."""
    from dualopt.atomic import json_text

    text = json_text(obj, **kw)
    assert json.loads(text) == json.loads(json.dumps(result._jsonable(obj), **kw))
    if kw.get("sort_keys") and isinstance(obj, dict):
        assert list(json.loads(text)) == sorted(str(k) for k in obj)


def test_json_text_layout_is_one_line_per_list_of_scalars_and_per_row():
    """The deliberate layout: objects one entry per line, a list of scalars on one line, rows one per line."""
    from dualopt.atomic import json_text

    doc = {"config": {"a": [2.0, -1.0], "x": None}, "series": {"y": [0.0, float("nan")],
                                                             "theta": np.array([[1.0, 2.0], [3.0, np.inf]])}}
    assert json_text(doc, indent=1) == (
        '{\n "config": {\n  "a": [2.0, -1.0],\n  "x": null\n },\n "series": {\n  "y": [0.0, null],\n'
        '  "theta": [\n   [1.0, 2.0],\n   [3.0, "inf"]\n  ]\n }\n}')
    with pytest.raises(ValueError):  # a non-finite float that reaches the encoder is an error, not a NaN token
        json_text({"y": [float("nan")]}, indent=1, ready=True)


def test_to_json_holds_the_values_of_to_dict():
    """``to_json`` (the layout, to_dict's values not converted twice) reads back as ``to_dict``."""
    res = run_config({"plant": "eq3.37", "controller": "dual-taylor", "alpha": 0.1, "lam": 1.0, "steps": 50}).run(0)
    res.series["u"] = res.series["u"].copy()
    res.series["u"][[1, 2]] = [np.nan, -np.inf]
    text = res.to_json()
    assert json.loads(text) == json.loads(json.dumps(res.to_dict(), indent=1, allow_nan=False))
    lines = text.splitlines()
    assert [line for line in lines if line.startswith('  "u": [')] == [
        '  "u": ' + json.dumps(res.to_dict()["series"]["u"]) + ","]  # a series on one line
    rows = [line for line in lines if line.startswith("   [")]
    assert len(rows) == 2 * 50 and json.loads(rows[0].rstrip(",")) == res.to_dict()["series"]["theta_hat"][0]
