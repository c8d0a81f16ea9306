"""The orchestrator: co-simulation of FMUs, scenarios, sweeps, results, interop, the paper study, the CLI.

Sub-packages, each one job (imports go downward: cli -> study -> sweep, interop, results -> scenario -> cosim):
`cosim` (run config, FMU files, the FMI master, blocks, references), `scenario` (scenario files and
their runs), `sweep` (preparing and executing many runs, executors, the resumable run store), `results`
(export, metrics, plots, aggregation, the atomic output folder), `interop` (SSP, libcosim, ecos),
`study` (the paper: robot identification, reproduce, report, figures), `cli` (the `eyecosim` command).
"""

__all__: list[str] = []
