"""EventList: the compiled engine's events, built when first read (dualopt.result)."""

import json
import pickle

import numpy as np

from dualopt.result import BatchResult, Event, EventList


def _events():
    return [Event(3, 0, "non-finite", "a", {"x": 1.0}), Event(5, 1, "diverged", "b")]


def _counting():
    calls = []

    def build():
        calls.append(1)
        return _events()

    return EventList(build=build), calls


def test_built_once_on_first_read():
    ev, calls = _counting()
    assert not ev.built and calls == []
    assert len(ev) == 2 and ev.built and calls == [1]
    assert [e.kind for e in ev] == ["non-finite", "diverged"] and ev[1].k == 5
    assert ev == _events() and _events() == ev
    assert calls == [1]


def test_behaves_as_the_list_after_building():
    ev, calls = _counting()
    ev.append(Event(9, 0, "x", "c"))  # a write reads it first: the built events stay
    assert [e.k for e in ev] == [3, 5, 9] and calls == [1]
    part = ev[:1]
    assert isinstance(part, EventList) and part.built and part == _events()[:1]
    assert EventList(_events()) == _events() and EventList() == [] and not EventList(build=list)


def test_pickles_as_its_events():
    ev, calls = _counting()  # its builder, a local function, does not pickle
    back = pickle.loads(pickle.dumps(ev))
    assert back.built and back == _events() and calls == [1]


def test_batch_result_reads_lazy_events():
    ev, calls = _counting()
    series = {"k": np.array([[1.0, 2.0]] * 2), "y": np.zeros((2, 2)), "y_ref": np.zeros((2, 2)),
              "u": np.zeros((2, 2)), "theta_hat": np.zeros((2, 2, 2)), "theta_true": np.zeros((2, 2, 2))}
    res = BatchResult(config={}, series=series, events=ev, stop_index=np.array([2, 2]))
    assert calls == []
    run1 = res.run(1)
    assert [e.kind for e in run1.events] == ["diverged"] and calls == [1]
    assert json.loads(json.dumps(run1.to_dict()))["events"][0]["kind"] == "diverged"
