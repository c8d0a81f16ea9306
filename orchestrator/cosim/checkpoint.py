"""Runs that share their start simulated once: a run's state saved at step k, the others go on from it.

Why: the from-rest studies (scenarios/paper_settled.toml) simulate every robot's settling, then a step
of one reference at t = 1.5 s. Two runs whose configurations are equal but for their references, and
whose reference tables are equal on t_0 … t_{k-1}, make the same FMI calls with the same numbers up to
step k. A `RunGroup` simulates the first of them (the leader) to t_k, saves the `Checkpoint` there,
lets the leader go on, and starts every other run (the followers) from it, so each follower simulates
only t_k … t_N.

A checkpoint holds everything a run's future depends on at t_k: each instance's FMU state, serialized
(fmi2GetFMUstate + fmi2SerializeFMUstate, so the bytes can cross processes; a follower has instances of
its own, which fmi2DeSerializeFMUstate + fmi2SetFMUstate bring to t_k), the master's value array, the
recorder's rows so far and the step index. A follower builds its run exactly as a run from t_0 does
(instantiation, parameters, the initial exchange, its own reference tables), restores the checkpoint
and steps k … N-1 with the same algorithm (the C kernel or the Python loop): its results are
bit-identical to the run simulated from t_0 (tests/test_checkpoint.py compares every signal and metric).

Bad input: a checkpoint that does not fit the follower (another layout or FMU) or that an FMU refuses
is a `CheckpointError`; `RunGroup.run_safely` then simulates that run from t_0 and says so once (log
and the run's ``start`` field), never a wrong result. ``RunResult.start`` says where each run of a group
started; ``loop`` keeps saying which loop stepped it. A leader whose state cannot be saved lets every
follower run from t_0 the same way.
"""
from __future__ import annotations

import logging
import os
import threading
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .config import RunConfig, RunResult
from .fmi2_cffi import FmiCallError, _library, ffi
from .run_state import Recorder, RunInstance, RunState

__all__ = ["CheckpointError", "Checkpoint", "save_checkpoint", "restore_checkpoint", "RunGroup", "GroupResult",
           "run_group", "state_problem"]

_log = logging.getLogger(__name__)

STATE_CDEF = """
typedef void* fmi2FMUstate;
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate);
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate);
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate);
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size);
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, char serializedState[], size_t size);
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const char serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate);
"""
_CDEF_LOCK = threading.Lock()


def _declare() -> None:
    """The state functions declared on the shared ffi, once per process (cffi refuses a second time)."""
    with _CDEF_LOCK:
        if not getattr(ffi, "_eyecosim_state_declared", False):
            ffi.cdef(STATE_CDEF)
            ffi._eyecosim_state_declared = True


_declare()


def _state_function(inst: RunInstance, name: str):
    """The FMU's own fmi2*FMUstate function ``name``; `CheckpointError` when the binary has none."""
    try:
        return getattr(_library(inst.info, inst.unzip_dir), name)
    except AttributeError:
        raise CheckpointError(f"FMU instance '{inst.name}': its binary has no {name}") from None


class CheckpointError(RuntimeError):
    """A state that cannot be saved or restored (names the instance, the function and why)."""


@dataclass(frozen=True)
class Checkpoint:
    """A run at step ``k``: each instance's serialized FMU state, the value array, the recorder's rows so far."""

    k: int
    states: tuple[tuple[str, str, bytes], ...]  # (instance name, FMU GUID, serialized FMU state)
    values: np.ndarray
    recorded_inputs: np.ndarray
    recorded_outputs: np.ndarray


def _check(inst: RunInstance, function: str, status: int) -> None:
    """The status of a state call as a `CheckpointError` (through `raise_for`, so a Fatal is counted)."""
    try:
        inst.raise_for(function, status)
    except FmiCallError as exc:
        raise CheckpointError(str(exc)) from None


def _serialize(inst: RunInstance) -> bytes:
    """fmi2GetFMUstate + fmi2SerializeFMUstate of one instance; the state freed again."""
    state = ffi.new("fmi2FMUstate *")
    _check(inst, "fmi2GetFMUstate", _state_function(inst, "fmi2GetFMUstate")(inst.component, state))
    try:
        size = ffi.new("size_t *")
        _check(inst, "fmi2SerializedFMUstateSize",
               _state_function(inst, "fmi2SerializedFMUstateSize")(inst.component, state[0], size))
        buffer = ffi.new("char[]", max(1, size[0]))
        _check(inst, "fmi2SerializeFMUstate",
               _state_function(inst, "fmi2SerializeFMUstate")(inst.component, state[0], buffer, size[0]))
        return bytes(ffi.buffer(buffer, size[0]))
    finally:
        _state_function(inst, "fmi2FreeFMUstate")(inst.component, state)


def _recorder(run: RunState) -> Recorder:
    recorder = run.observers[0] if run.observers else None
    if not isinstance(recorder, Recorder):
        raise CheckpointError("the run has no recorder as its first observer")
    return recorder


def save_checkpoint(run: RunState, k: int) -> Checkpoint:
    """The state of ``run`` after its step k-1 (every instance at t_k); `CheckpointError` if an FMU
    refuses. Saving changes nothing in the run."""
    recorder = _recorder(run)
    states = tuple((inst.name, inst.info.guid, _serialize(inst)) for inst in run.instances)
    # the rows recorded so far (inputs at t_0 … t_{k-1}, outputs at t_0 … t_k); the others are unwritten
    inputs, outputs = (k - 1) // run.interval + 1, k // run.interval + 1
    return Checkpoint(k, states, run.values.copy(), recorder.inputs[:inputs].copy(), recorder.outputs[:outputs].copy())


def restore_checkpoint(run: RunState, checkpoint: Checkpoint) -> int:
    """Bring ``run`` (instances initialized, nothing stepped) to the checkpoint; the step to go on from.

    `CheckpointError` naming what does not fit: the instances (names, GUIDs), the value layout, the
    recorder's shape, or a state the FMU refuses (fmi2DeSerializeFMUstate / fmi2SetFMUstate)."""
    recorder = _recorder(run)
    names = [(inst.name, inst.info.guid) for inst in run.instances]
    if names != [(name, guid) for name, guid, _ in checkpoint.states]:
        raise CheckpointError(f"the checkpoint holds instances {[s[:2] for s in checkpoint.states]}; "
                              f"the run has {names}")
    if not 0 < checkpoint.k <= run.n_steps:
        raise CheckpointError(f"the checkpoint's step {checkpoint.k} is outside the run's 1 … {run.n_steps}")
    rows = ((checkpoint.k - 1) // run.interval + 1, checkpoint.k // run.interval + 1)
    if (checkpoint.values.shape != run.values.shape
            or checkpoint.recorded_inputs.shape != (rows[0], recorder.inputs.shape[1])
            or checkpoint.recorded_outputs.shape != (rows[1], recorder.outputs.shape[1])):
        raise CheckpointError(f"the checkpoint's value layout {checkpoint.values.shape} / recorded rows "
                              f"{checkpoint.recorded_inputs.shape} does not fit the run's {run.values.shape} / "
                              f"{(rows[0], recorder.inputs.shape[1])}")
    for inst, (_, _, blob) in zip(run.instances, checkpoint.states, strict=True):
        state = ffi.new("fmi2FMUstate *")
        data = ffi.new("char[]", blob) if blob else ffi.new("char[]", 1)
        _check(inst, "fmi2DeSerializeFMUstate",
               _state_function(inst, "fmi2DeSerializeFMUstate")(inst.component, data, len(blob), state))
        try:
            _check(inst, "fmi2SetFMUstate", _state_function(inst, "fmi2SetFMUstate")(inst.component, state[0]))
        finally:
            if not inst.fatal:
                _state_function(inst, "fmi2FreeFMUstate")(inst.component, state)
    run.values[:] = checkpoint.values  # in place: the FMI buffers point into this array
    recorder.inputs[:rows[0]] = checkpoint.recorded_inputs
    recorder.outputs[:rows[1]] = checkpoint.recorded_outputs
    return checkpoint.k


@dataclass
class GroupResult(RunResult):
    """What a `RunGroup` returns: the result of each of its runs, in order (``members``)."""

    members: list[RunResult] = field(default_factory=list)


@dataclass(frozen=True)
class RunGroup:
    """Runs equal up to step ``split`` (same configuration but the references, equal reference tables on
    t_0 … t_{split-1}); the first is simulated whole, the others from its state at t_split.

    It stands where a `RunConfig` stands in an executor: ``run_id``, ``labels`` and the grid are the
    leader's, ``n_runs`` scales the time limit, and `run_safely` (which the master's ``run_safely``
    calls) returns a `GroupResult`."""

    configs: tuple[RunConfig, ...]
    split: int

    @property
    def run_id(self) -> str:
        return self.configs[0].run_id

    @property
    def labels(self):
        return self.configs[0].labels

    @property
    def start_time(self) -> float:
        return self.configs[0].start_time

    @property
    def stop_time(self) -> float:
        return self.configs[0].stop_time

    @property
    def step_size(self) -> float:
        return self.configs[0].step_size

    @property
    def n_runs(self) -> int:
        return len(self.configs)

    def run_safely(self) -> GroupResult:
        """Every run of the group (`run_group`), failures as failed results."""
        members = run_group(self.configs, self.split)
        failed = [r for r in members if r.status != "ok"]
        return GroupResult(run_id=self.run_id, labels=dict(self.labels), status="failed" if failed else "ok",
                           error=failed[0].error if failed else None, members=members,
                           wall_time_s=sum(r.wall_time_s for r in members))


def _started(result: RunResult, note: str) -> RunResult:
    """``result`` with ``start`` saying where it started (the loop field keeps saying which loop ran)."""
    if result.status == "ok":
        result.start = note
    return result


def run_group(configs: Sequence[RunConfig], split: int,
              simulate_safely: Callable[..., RunResult] | None = None) -> list[RunResult]:
    """The leader simulated whole, its checkpoint saved at step ``split``; each follower from it (from
    t_0 when there is none or it does not restore, said once). Results in the order of ``configs``."""
    from .master import run_safely  # here: the master module is not needed to read a checkpoint

    runner = simulate_safely or run_safely
    leader, followers = configs[0], configs[1:]
    saved: list[Checkpoint] = []
    problems: list[str] = []

    def save(run: RunState) -> None:
        try:
            saved.append(save_checkpoint(run, split))
        except CheckpointError as exc:
            problems.append(str(exc))

    t_split = leader.start_time + split * leader.step_size
    results = [runner(leader, save_at=(split, save))]
    if problems or not saved:
        why = problems[0] if problems else f"the leader '{leader.run_id}' stopped before t = {t_split!r} s"
        if problems:
            _log.warning("run '%s': its state at t = %r s was not saved (%s); %d run(s) simulated from t = 0",
                         leader.run_id, t_split, why, len(followers))
        return results + [_started(runner(config), f"simulated from t = 0 ({why})") for config in followers]
    _started(results[0], f"t = 0; its state at t = {t_split!r} s started {len(followers)} other run(s)")
    checkpoint = saved[0]
    for config in followers:
        results.append(_follower(runner, config, checkpoint, leader.run_id, t_split))
    return results


def _follower(runner, config: RunConfig, checkpoint: Checkpoint, leader: str, t_split: float) -> RunResult:
    """One follower from the checkpoint; from t_0 when it does not restore (said once)."""
    refused: list[str] = []

    def restore(run: RunState) -> int:
        try:
            return restore_checkpoint(run, checkpoint)
        except CheckpointError as exc:
            refused.append(str(exc))
            raise

    result = runner(config, resume=restore)
    if not refused:
        return _started(result, f"from the state of run '{leader}' at t = {t_split!r} s")
    _log.warning("run '%s': the state of run '%s' at t = %r s did not restore (%s); simulated from t = 0",
                 config.run_id, leader, t_split, refused[0])
    return _started(runner(config), f"simulated from t = 0 (the saved state did not restore: {refused[0]})")


_capability_memo: dict[tuple[str, int, int], str | None] = {}


def state_problem(path: str) -> str | None:
    """Why the FMU at ``path`` cannot have its state saved and restored in another instance (its model
    description's CoSimulation ``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` not "true"), or None."""
    from fmibuild.archive import inspect_fmu

    st = os.stat(path)
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _capability_memo:
        root = inspect_fmu(path).root
        element = root.find("CoSimulation") if root is not None else None
        missing = [flag for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate")
                   if element is None or element.get(flag, "false").strip().lower() != "true"]
        _capability_memo[key] = (f"FMU '{os.path.basename(path)}' has {' and '.join(missing)} false"
                                 if missing else None)
    return _capability_memo[key]
