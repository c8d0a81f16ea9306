"""A pythonfmu FMU that leaks address space: ``LeakPlant`` maps ``leak_mib`` MiB of anonymous memory
at every step from ``leak_time`` on and keeps it (never touched, so it costs address space, not RAM),
as a leaking FMU would; y = u otherwise."""
from __future__ import annotations

from pathlib import Path

__all__ = ["build_leak_plant"]

_SOURCE = '''
import mmap
from pythonfmu.fmi2slave import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class LeakPlant(Fmi2Slave):
    """Maps leak_mib MiB a step from leak_time on and never unmaps it (test fixture)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.leak_time = 0.0
        self.leak_mib = 1024.0
        self.u = 0.0
        self.y = 0.0
        self.kept = []
        for name in ("leak_time", "leak_mib"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= self.leak_time:
            self.kept.append(mmap.mmap(-1, int(self.leak_mib) << 20, flags=mmap.MAP_PRIVATE))
        self.y = self.u
        return True
'''


def build_leak_plant(out_dir: Path) -> Path:
    """Build LeakPlant.fmu into ``out_dir``."""
    from pythonfmu.builder import FmuBuilder

    src = Path(out_dir) / "src_leak_plant"
    src.mkdir(parents=True, exist_ok=True)
    script = src / "eyecosim_leak_plant.py"
    script.write_text(_SOURCE)
    return Path(FmuBuilder.build_FMU(script, dest=Path(out_dir) / "LeakPlant.fmu"))
