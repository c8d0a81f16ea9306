"""A pythonfmu FMU that takes its host process down on demand, and a small loop around it.

``CrashPlant``: x_{k+1} = a x_k + b u_k, y = x, with the Real parameters ``crash_time`` and
``crash_mode``; from ``crash_time`` on, do_step
* mode 1: ``os._exit(3)`` (the process exits with code 3),
* mode 2: reads address 0 with ``ctypes.string_at(0)`` (SIGSEGV),
* mode 3: sends itself SIGKILL (what the OOM killer does),
* mode 4: caps its process's address space with ``resource.setrlimit(RLIMIT_AS)`` at the current
  size + 256 MiB and allocates 16 MiB blocks until ``MemoryError`` stops it (the exception becomes
  fmi2Fatal: the run fails, the process survives and is retired).
"""
from __future__ import annotations

from pathlib import Path

from orchestrator.cosim.config import Connection, FmuInstance, RunConfig

__all__ = ["CRASH_MODES", "build_crash_plant", "crash_loop_runs"]

# mode -> (name, the reason the executor must report)
CRASH_MODES: dict[int, tuple[str, str]] = {
    1: ("exit", "the worker process exited with code 3 during the run"),
    2: ("segfault", "the worker process was killed by SIGSEGV during the run"),
    3: ("sigkill", "the worker process was killed by SIGKILL during the run"),
    4: ("memory", "'plant': fmi2DoStep returned Fatal"),
}

_SOURCE = '''
import ctypes
import os
import resource
import signal
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


def _address_space_bytes():
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


class CrashPlant(Fmi2Slave):
    """First-order plant that crashes its host process in the way crash_mode says (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.5
        self.b = 1.0
        self.crash_time = 1e300
        self.crash_mode = 0.0
        self.u = 0.0
        self.y = 0.0
        for name in ("a", "b", "crash_time", "crash_mode"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= self.crash_time:
            mode = int(self.crash_mode)
            if mode == 1:
                os._exit(3)
            if mode == 2:
                ctypes.string_at(0)
            if mode == 3:
                os.kill(os.getpid(), signal.SIGKILL)
            if mode == 4:
                limit = _address_space_bytes() + (256 << 20)
                resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))
                blocks = []
                try:
                    while True:
                        blocks.append(bytearray(16 << 20))
                except MemoryError:
                    count = len(blocks)
                    blocks.clear()
                    raise MemoryError(f"crash plant: address space exhausted after {count} blocks of 16 MiB")
        self.y = self.a * self.y + self.b * self.u
        return True
'''


def build_crash_plant(out_dir: Path) -> Path:
    """Build CrashPlant.fmu into ``out_dir``."""
    from pythonfmu.builder import FmuBuilder

    src = Path(out_dir) / "src_crash_plant"
    src.mkdir(parents=True, exist_ok=True)
    script = src / "eyecosim_crash_plant.py"
    script.write_text(_SOURCE)
    return Path(FmuBuilder.build_FMU(script, dest=Path(out_dir) / "CrashPlant.fmu"))


def crash_loop_runs(plant: str, gain: str, modes: tuple[int, ...]) -> list[RunConfig]:
    """One loop (ToyGain -> CrashPlant) per entry of ``modes`` (0 = no crash), 100 steps of 5 ms,
    crashing at t = 0.1 s; gains differ per run so the healthy runs differ."""
    runs = []
    for index, mode in enumerate(modes):
        runs.append(RunConfig(
            run_id=f"r{index}_{CRASH_MODES.get(mode, ('ok',))[0]}", labels={"mode": str(mode)},
            fmus=(FmuInstance("ctrl", gain, {"g": 0.2 + 0.1 * index, "r": 1.0}),
                  FmuInstance("plant", plant, {"a": 0.9, "b": 0.2, "crash_mode": float(mode),
                                               "crash_time": 0.1 if mode else 1e300})),
            connections=(Connection(("plant", "y"), ("ctrl", "y")), Connection(("ctrl", "u"), ("plant", "u"))),
            references=(), start_time=0.0, stop_time=0.5, step_size=0.005, order=("ctrl", "plant")))
    return runs
