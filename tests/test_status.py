"""One definition of a run's status: :class:`servogen.errors.Status`, carried by the error
classes and read by :func:`servogen.errors.status_of`; the loop and the sweep use it."""

from __future__ import annotations

import pytest

from servogen import errors as E
from servogen.errors import Status, status_of


@pytest.mark.parametrize("exc,status", [
    (E.DivergenceError("x"), "diverged"),
    (E.NonFiniteError("x"), "non-finite"),
    (E.MarkerLostError("x"), "lost"),
    (E.SingularConfigurationError("x"), "singular"),
    (E.UnreachableError("x"), "singular"),
    (E.WorkspaceError("x"), "singular"),
    (E.NonFiniteMeasurementError("x"), "non-finite"),
    (E.StopRequested("x"), "interrupted"),
    (E.ScenarioError("x"), "error"),
    (ValueError("x"), "error"),
    (KeyboardInterrupt(), "error"),
])
def test_status_of_each_error(exc, status):
    assert status_of(exc) == status and isinstance(status_of(exc), Status)


def test_status_is_a_string_with_every_value():
    assert [str(s) for s in Status] == ["ok", "interrupted", "diverged", "non-finite",
                                        "singular", "lost", "error"]
    assert Status.NON_FINITE == "non-finite" and f"{Status.LOST}" == "lost"


def test_end_of_run_takes_the_errors_status():
    from servogen.sim.loop import end_of_run

    finish = lambda k, st, msg: ("result", k, st, msg)
    assert end_of_run(E.MarkerLostError("gone"), 0, finish) == ("lost", "gone")
    assert end_of_run(E.NonFiniteError("nan"), 0, finish) == ("non-finite", "nan")
    assert end_of_run(E.SingularConfigurationError("s"), 5, finish) == ("singular", "s")
    assert end_of_run(E.NonFiniteMeasurementError("m"), 5, finish) == ("non-finite", "m")
    # at the start, bad input: raised again with the samples so far
    e = E.SingularConfigurationError("start")
    with pytest.raises(E.SingularConfigurationError) as info:
        end_of_run(e, 0, finish)
    assert info.value.result == ("result", 0, "error", "SingularConfigurationError: start")
    with pytest.raises(E.ScenarioError):
        end_of_run(E.ScenarioError("bad"), 7, finish)


def test_sweep_totals_count_every_status():
    import pandas as pd

    from servogen.sweep.results import totals

    df = pd.DataFrame({"status": ["ok", "lost", "lost", "interrupted"]})
    t = totals(df)
    assert set(t) == {str(s) for s in Status} | {"total"}
    assert t["lost"] == 2 and t["ok"] == 1 and t["interrupted"] == 1 and t["total"] == 4


def test_a_sweep_row_of_a_failing_run_has_its_status(monkeypatch):
    from servogen.sweep import execute
    from servogen.sweep.expand import RunPoint

    def boom(*a, **k):
        raise E.WorkspaceError("leaves")

    monkeypatch.setattr(execute, "_simulate", boom)
    row = execute.run_point(RunPoint(3, {"a": 1}, {}))
    assert row["status"] == "singular" and type(row["status"]) is str
    assert row["message"] == "WorkspaceError: leaves"
