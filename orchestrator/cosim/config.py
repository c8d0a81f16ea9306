"""What one co-simulation run is: the typed hand-over from a scenario file to the master.

`orchestrator.scenario` turns a TOML scenario (and its sweep axes) into a list of `RunConfig`; the
master (`orchestrator.cosim.master`) runs one `RunConfig` and returns a `RunResult`. Both are plain, frozen,
picklable data, so a run can be sent to another process or machine and is a deterministic function of
its configuration.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Mapping, Union, get_args

if TYPE_CHECKING:
    import numpy

__all__ = [
    "ParameterValue",
    "FmuInstance",
    "SaturationConfig",
    "Connection",
    "ReferenceConfig",
    "RunConfig",
    "RunResult",
    "Status",
    "STATUSES",
    "ALGORITHMS",
]

ParameterValue = Union[float, int, bool, str]


@dataclass(frozen=True)
class FmuInstance:
    """One FMU instance of a run: its instance name, the archive and the start values to set."""

    name: str
    path: str
    parameters: Mapping[str, ParameterValue] = field(default_factory=dict)


@dataclass(frozen=True)
class SaturationConfig:
    """A block on a connection: clamp to [lower, upper], then limit the rate of change (units/s)."""

    lower: float = float("-inf")
    upper: float = float("inf")
    rate_limit: float | None = None


@dataclass(frozen=True)
class Connection:
    """`source` output -> `target` input, each as (instance, variable), with an optional block."""

    source: tuple[str, str]
    target: tuple[str, str]
    block: SaturationConfig | None = None


@dataclass(frozen=True)
class ReferenceConfig:
    """A reference signal driving one input: ``kind`` names the signal, ``params`` its settings.

    Kinds (see `orchestrator.cosim.references`): ``constant``, ``step``, ``multistep``, ``sine``, ``ramp``,
    ``cone``, ``csv``. The master evaluates it at every communication point t_k.
    """

    target: tuple[str, str]
    kind: str
    params: Mapping[str, object] = field(default_factory=dict)


# The names before issue 19 item 8 (they clashed with Saturation.fmu / the controller runtime's
# Saturation and Reference.fmu); kept, outside __all__, for code written against them.
Saturation = SaturationConfig
Reference = ReferenceConfig


#: The outcome of a run (`RunResult.status`) and of a sweep (`SweepReport.status`): one type for both,
#: plain text (what the run files, HDF5, MAT and JSON outputs hold).
Status = Literal["ok", "failed"]
STATUSES: tuple[Status, ...] = get_args(Status)


#: The master algorithms a run may ask for (`orchestrator.cosim.algorithms`, one class each).
ALGORITHMS: tuple[str, ...] = ("gauss-seidel", "jacobi", "sampled")


@dataclass(frozen=True)
class RunConfig:
    """Everything one run needs. ``labels`` carries the sweep coordinates (controller, plant, ...)."""

    run_id: str
    fmus: tuple[FmuInstance, ...]
    connections: tuple[Connection, ...]
    references: tuple[ReferenceConfig, ...]
    start_time: float
    stop_time: float
    step_size: float
    algorithm: str = "gauss-seidel"  # one of ALGORITHMS
    record: tuple[tuple[str, str], ...] = ()  # (instance, variable); empty = every output
    output_interval: int = 1  # record every n-th communication point
    labels: Mapping[str, str] = field(default_factory=dict)
    # The instances stepped in this order by Gauss-Seidel (and by Jacobi, where the order is moot).
    order: tuple[str, ...] = ()


@dataclass
class RunResult:
    """The outcome of one run: recorded signals (columns keyed ``instance.variable``) or an error."""

    run_id: str
    labels: Mapping[str, str]
    status: Status  # "ok" or "failed"
    time: "numpy.ndarray | None" = None  # the recorded communication points, t_k = t0 + k*h
    signals: dict[str, "numpy.ndarray"] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    error: str | None = None
    wall_time_s: float = 0.0
    fmu_time_s: float = 0.0
    # which loop stepped the run: "C kernel", or "Python: <why not the kernel>" (`orchestrator.cosim.kernel`)
    loop: str = ""
    # where the run started when not simply at t_0: "from the state of run '<id>' at t = <t> s", or why a
    # saved state was not used (`orchestrator.cosim.checkpoint`); not in the manifest, as the grouping
    # depends on which runs a resumed sweep still runs
    start: str = ""

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"run '{self.run_id}': status {self.status!r}; expected one of {', '.join(STATUSES)}")
