"""Work in forked processes (orchestrator.results.forked): values in order, errors raised here."""
from __future__ import annotations

import os

import pytest

from orchestrator.results import forked

pytestmark = pytest.mark.skipif(not forked.can_fork(), reason="needs fork")


def test_tasks_run_in_several_processes_and_their_values_come_back_in_order():
    values = forked.in_processes([lambda i=i: (i * i, os.getpid()) for i in range(7)], jobs=3)
    assert [v for v, _ in values] == [i * i for i in range(7)]
    assert len({pid for _, pid in values}) == 3 and values[0][1] == os.getpid()  # share 0 is this process's


def test_an_exception_in_a_forked_task_is_raised_here():
    def fail():
        raise KeyError("task 4 of a forked share")

    tasks = [lambda: 1] * 4 + [fail] + [lambda: 1] * 3
    with pytest.raises(KeyError, match="task 4 of a forked share"):
        forked.in_processes(tasks, jobs=2)


def test_a_forked_process_that_dies_is_an_error_naming_it():
    child = forked.Forked(os._exit, 3)
    with pytest.raises(forked.ForkedError, match=r"_exit: its process ended without an answer \(exit code 3\)"):
        child.join()
    child.kill()


def test_one_job_or_one_task_runs_here():
    assert forked.in_processes([os.getpid], jobs=4) == [os.getpid()]
    assert forked.in_processes([os.getpid, os.getpid], jobs=1) == [os.getpid()] * 2
    assert forked.in_processes([], jobs=2) == []
