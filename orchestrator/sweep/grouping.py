"""The sweep's runs that share their start, grouped so that the start is simulated once.

`group_runs(configs, jobs)` puts together the runs whose configurations are equal but for their
references (same FMUs, parameters, connections and saturations, grid, algorithm, recording; the same
reference targets) and whose reference tables are bit-equal on t_0 … t_{k-1}: each group is one task,
a `orchestrator.cosim.checkpoint.RunGroup` that simulates its first run whole and starts the others from
its state at t_k (for scenarios/paper_settled.toml: the step_phi and step_gamma run of each controller,
robot and saturation share the 1.5 s of settling before the step). `GroupingExecutor` wraps an
executor: it hands it the groups and gives back one result per run, in the order of ``configs``, so
the run store, the progress and the result files see runs as before.

No group forms (each run runs alone, as before) for a run space too large to expand (`_MAX_GROUPED`), a run whose algorithm cannot be
resumed (jacobi), a rate-limited saturation (a block with a state of its own), an FMU without
``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` (a third party's), or a shared start shorter than
`MIN_SHARED_FRACTION` of the run. A group holds at most ``len(configs) / (2 jobs)`` runs (at least 2),
so every worker still has tasks. Only the local pool and the in-process executor get groups
(`TAKES_GROUPS`; the Dask executor rewrites each run's FMU paths). ``EYECOSIM_STATE_REUSE=off`` turns
grouping off.
"""
from __future__ import annotations

import dataclasses
import logging
import os
from typing import Sequence

import numpy as np

from orchestrator.cosim.checkpoint import GroupResult, RunGroup, state_problem
from orchestrator.cosim.config import ReferenceConfig, RunConfig, RunResult
from orchestrator.cosim.master import RunConfigError, reference_tables, time_grid
from orchestrator.scenario.run_space import CHECK_EVERY_RUN_UP_TO

from .executors import Executor, InProcessExecutor, LocalExecutor, Progress

__all__ = ["REUSE_ENV", "MIN_SHARED_FRACTION", "group_runs", "GroupingExecutor"]

REUSE_ENV = "EYECOSIM_STATE_REUSE"
#: a group forms only when its runs share at least this fraction of their steps (else saving the
#: state costs about what it saves)
MIN_SHARED_FRACTION = 0.1
#: the executors that run a `RunGroup` task as they run a RunConfig (through the master's run_safely)
TAKES_GROUPS = (LocalExecutor, InProcessExecutor)
_MAX_GROUPED = CHECK_EVERY_RUN_UP_TO  # above it prepare() leaves the runs lazy, and so does the grouping
_log = logging.getLogger(__name__)


def reuse_switched_off() -> bool:
    return os.environ.get(REUSE_ENV, "").strip().lower() in ("off", "0", "no", "false")


def _why_not(config: RunConfig) -> str | None:
    """Why ``config`` cannot start from another run's state (None: it can)."""
    if config.algorithm not in ("sampled", "gauss-seidel"):
        return f"algorithm '{config.algorithm}' cannot resume a run"
    if any(c.block is not None and c.block.rate_limit is not None for c in config.connections):
        return "a rate-limited connection block"
    if not config.references:
        return "no references"
    for fmu in config.fmus:
        problem = state_problem(fmu.path)
        if problem:
            return problem
    return None


def _key(config: RunConfig) -> str:
    """The configuration but run id, labels and the references' signals (their targets stay)."""
    references = tuple(ReferenceConfig(r.target, "", {}) for r in config.references)
    return repr(dataclasses.replace(config, run_id="", labels={}, references=references))


def _first_difference(a: np.ndarray, b: np.ndarray) -> int:
    """The first grid index where the reference tables differ in any bit (len when none)."""
    differs = (a.view(np.uint64) != b.view(np.uint64)).any(axis=0)
    where = np.flatnonzero(differs)
    return int(where[0]) if where.size else a.shape[1]


def group_runs(configs: Sequence[RunConfig], jobs: int = 1) -> tuple[Sequence[RunConfig | RunGroup], str | None]:
    """The tasks for ``configs`` (groups and single runs, in the order of their first run) and, when no
    group formed, why (None when one did)."""
    if reuse_switched_off():
        return configs, f"{REUSE_ENV}={os.environ[REUSE_ENV]}"
    if len(configs) > _MAX_GROUPED:  # a lazy run space stays lazy
        return configs, f"more than {_MAX_GROUPED} runs (a run space that is not expanded)"
    configs = list(configs)  # drawn once (the run store's tracking sees every run taken)
    buckets: dict[str, list[int]] = {}
    reasons: list[str] = []
    for index, config in enumerate(configs):
        why = _why_not(config)
        if why is None:
            buckets.setdefault(_key(config), []).append(index)
        else:
            reasons.append(why)
    limit = max(2, len(configs) // (2 * max(1, jobs)))
    leader_of: dict[int, RunGroup] = {}
    member: set[int] = set()
    memo: dict = {}
    for indices in buckets.values():
        if len(indices) > 1:
            for group_indices, split in _split_bucket(configs, indices, limit, memo):
                leader_of[group_indices[0]] = RunGroup(tuple(configs[i] for i in group_indices), split)
                member.update(group_indices[1:])
    tasks = [leader_of.get(i, config) for i, config in enumerate(configs) if i not in member]
    why = None if leader_of else (reasons[0] if reasons else "no two runs share their start")
    return tasks, why


def _table(config: RunConfig, ref: ReferenceConfig, n_steps: int, memo: dict) -> np.ndarray:
    """One reference on the run's grid, evaluated once per sweep (the master's own evaluation)."""
    key = (repr(ref), repr(config.start_time), repr(config.step_size), n_steps)
    if key not in memo:
        [table] = reference_tables(dataclasses.replace(config, references=(ref,)), n_steps)
        memo[key] = np.asarray(table, dtype=np.float64)
    return memo[key]


def _split_bucket(configs: Sequence[RunConfig], indices: list[int], limit: int,
                  memo: dict) -> list[tuple[list[int], int]]:
    """Groups (run indices, shared steps) of one bucket: each leader takes the runs whose tables agree
    with its own long enough, at most ``limit`` runs."""
    first = configs[indices[0]]
    try:
        n_steps = time_grid(first.start_time, first.stop_time, first.step_size)
        tables = {i: np.stack([_table(configs[i], ref, n_steps, memo) for ref in configs[i].references])
                  for i in indices}
    except (RunConfigError, ValueError, FloatingPointError):  # the run itself will say what is wrong
        return []
    least = max(1, int(np.ceil(MIN_SHARED_FRACTION * n_steps)))
    left, groups = list(indices), []
    while len(left) > 1:
        leader, rest = left[0], left[1:]
        shared = {i: min(_first_difference(tables[leader], tables[i]), n_steps) for i in rest}
        taken = [i for i in rest if shared[i] >= least][:limit - 1]
        if taken:
            groups.append(([leader, *taken], min(shared[i] for i in taken)))
        left = [i for i in rest if i not in taken]
    return groups


def _expand(task: RunConfig | RunGroup, result: RunResult) -> list[RunResult]:
    """One result per run of ``task``: a group's members, or its failure for each of its runs."""
    if not isinstance(task, RunGroup):
        return [result]
    if isinstance(result, GroupResult) and len(result.members) == task.n_runs:
        return list(result.members)
    return [RunResult(run_id=c.run_id, labels=dict(c.labels), status="failed",
                      error=f"{result.error or 'no result'} (in the task of run '{task.run_id}', "
                            f"{task.n_runs} runs from one saved state)")
            for c in task.configs]


class _Unpacking:
    """The progress of the wrapped executor: a task's result becomes its runs' results."""

    def __init__(self, tasks: Sequence[RunConfig | RunGroup], progress: Progress | None):
        self.by_id = {task.run_id: task for task in tasks}
        self.progress = progress
        self.expanded: dict[str, list[RunResult]] = {}

    def results(self, task, result: RunResult) -> list[RunResult]:
        if task.run_id not in self.expanded:
            self.expanded[task.run_id] = _expand(task, result)
        return self.expanded[task.run_id]

    def update(self, result: RunResult) -> None:
        task = self.by_id.get(result.run_id)
        for each in (self.results(task, result) if task is not None else [result]):
            if self.progress is not None:
                self.progress.update(each)


class GroupingExecutor:
    """Wraps an executor: runs that share their start go as one `RunGroup` task (`group_runs`)."""

    def __init__(self, executor: Executor):
        self.executor = executor
        self.note: str | None = None  # why no group formed in the last run, None when some did

    @property
    def jobs(self) -> int | None:
        return getattr(self.executor, "jobs", None)

    def run(self, configs: Sequence[RunConfig], progress: Progress | None = None) -> list[RunResult]:
        if not isinstance(self.executor, TAKES_GROUPS):  # e.g. Dask's, which rewrites each run's FMU paths
            self.note = f"{type(self.executor).__name__} takes single runs only"
            return self.executor.run(configs, progress)
        tasks, self.note = group_runs(configs, self.jobs or 1)
        if self.note is None:
            groups = sum(isinstance(t, RunGroup) for t in tasks)
            _log.info("%d run(s) in %d task(s): %d group(s) simulate their shared start once",
                      len(configs), len(tasks), groups)
        else:
            _log.info("runs do not share a saved state: %s", self.note)
        if len(tasks) == len(configs):
            return self.executor.run(tasks, progress)  # no group: the runs as they came (a lazy one stays lazy)
        unpacking = _Unpacking(tasks, progress)
        raw = self.executor.run(tasks, unpacking)
        by_id = {}
        for task, result in zip(tasks, raw, strict=True):
            for each in unpacking.results(task, result):
                by_id[each.run_id] = each
        return [by_id[config.run_id] for config in configs]
