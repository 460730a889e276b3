"""The helper process that imports ahead and shares work out (servogen.util.prefork, issue
21: figures drawn beside the run): the same results as in the caller, errors that keep
their kind, nothing left behind, and a fall-back when the helper is gone."""

import errno
import os
import signal
import sys

import pytest

from servogen.util import prefork

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux")


def _square_all(common, group):
    return [common * x * x for x in group], os.getpid()


def _fail(common, group):
    if group == "full":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/results/figures/x.png")
    return group


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is not alive
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


def test_map_gives_the_callers_results_from_other_processes():
    with prefork.start(fork=True) as helper:
        assert helper.pid and helper.pid != os.getpid()
        out = helper.map(_square_all, 2, [[1, 2], [3], [4, 5, 6]])
        assert [v for v, _ in out] == [[2, 8], [18], [32, 50, 72]]
        pids = {p for _, p in out}
        assert len(pids) == 3 and os.getpid() not in pids and helper.pid in pids
        again = helper.map(_square_all, 1, [[7]])  # a second request to the same helper
        assert again[0][0] == [49]
    with prefork.start(fork=False) as local:
        assert local.pid is None
        assert local.map(_square_all, 2, [[1, 2], [3]]) == [([2, 8], os.getpid()),
                                                           ([18], os.getpid())]


def test_an_error_in_a_job_is_raised_in_the_caller_with_its_errno():
    with prefork.start(fork=True) as helper, pytest.raises(OSError) as e:
        helper.map(_fail, None, ["ok", "full"])
    assert e.value.errno == errno.ENOSPC and e.value.filename == "/results/figures/x.png"


def test_no_process_outlives_the_block():
    with prefork.start(fork=True) as helper:
        out = helper.map(_square_all, 1, [[1], [2]])
        pids = [p for _, p in out]
    assert not any(_alive(p) for p in pids)
    with prefork.start("servogen.sim.figures:warm_up", fork=True) as helper:  # still warming
        pid = helper.pid
    assert not _alive(pid)


def test_a_helper_ignores_ctrl_c_and_a_dead_helper_means_work_in_the_caller():
    with prefork.start(fork=True) as helper:
        os.kill(helper.pid, signal.SIGINT)  # Ctrl-C is the caller's to honour
        assert helper.map(_square_all, 1, [[3]])[0][0] == [9]
        os.kill(helper.pid, signal.SIGKILL)
        os.waitpid(helper.pid, 0)
        out = helper.map(_square_all, 1, [[2], [5]])
        assert out == [([4], os.getpid()), ([25], os.getpid())]
        assert helper.pid is None


def test_data_that_does_not_pickle_is_worked_on_in_the_caller():
    with prefork.start(fork=True) as helper:
        unpicklable = (lambda: 0,)
        assert helper.map(_first, unpicklable, [[1]]) == [unpicklable[0]]
        assert helper.pid is not None  # still there for the next request


def _first(common, group):
    return common[0]


def test_no_fork_where_it_cannot_help(monkeypatch):
    monkeypatch.setattr(prefork, "usable_cpus", lambda: 1)
    assert not prefork.can_fork() and prefork.start().pid is None
    monkeypatch.setattr(prefork, "usable_cpus", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.5, 1.0, 1.0))  # no idle core
    assert prefork.spare_cpus() == 0.5 and not prefork.can_fork()
