"""``eyecosim export-ssp SCENARIO [--out F.ssp] [--run RUN_ID]``: one run of a scenario as an SSP 1.0 file.

The archive holds the FMUs, a Saturation.fmu instance per pair of saturated connections, a
Reference.fmu instance per reference signal, one .ssv per component and the default experiment
(see `orchestrator.interop.ssp`). ``eyecosim run F.ssp`` reads it back (`orchestrator.interop.ssp_load.load_ssp`).
"""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``export-ssp``."""
    parser.add_argument("scenario", help="scenario file (TOML)")
    parser.add_argument("--out", metavar="F.ssp", default=None,
                        help="archive to write (default: <run id>.ssp in the current folder)")
    parser.add_argument("--run", metavar="RUN_ID", default=None,
                        help="which run of the scenario's sweep (default: the first)")
    parser.add_argument("--fmu-dir", metavar="DIR", default=None,
                        help="folder of the built FMUs (default: the project's fmus/)")
    parser.add_argument("--saturation-fmu", metavar="FMU", default=None,
                        help="Saturation.fmu to use for saturation blocks (default: <fmu dir>/Saturation.fmu)")


def run(args: argparse.Namespace) -> int:
    """Export the chosen run; errors go through the parser (exit code 2) with the file named."""
    from orchestrator.interop.ssp import SspError, default_saturation_fmu
    from orchestrator.interop.ssp_export import export_ssp
    from orchestrator.scenario import ScenarioError, expand_runs, load_scenario

    parser = getattr(args, "parser", None)

    def fail(message: str) -> int:
        if parser is not None:
            parser.error(message)  # raises SystemExit(2)
        raise SystemExit(f"eyecosim export-ssp: error: {message}")

    try:
        runs = expand_runs(load_scenario(args.scenario, fmu_dir=args.fmu_dir))
    except ScenarioError as exc:
        return fail(str(exc))
    if args.run is None:
        chosen = runs[0]
    else:
        matching = [r for r in runs if r.run_id == args.run]
        if not matching:
            shown = ", ".join(r.run_id for r in runs[:20]) + (" ..." if len(runs) > 20 else "")
            return fail(f"scenario '{args.scenario}' has no run '{args.run}'; its runs are: {shown}")
        chosen = matching[0]
    saturation = args.saturation_fmu or (Path(args.fmu_dir) / "Saturation.fmu" if args.fmu_dir
                                         else default_saturation_fmu())
    out = Path(args.out) if args.out else Path(f"{chosen.run_id}.ssp")
    try:
        written = export_ssp(chosen, out, saturation_fmu=saturation)
    except SspError as exc:
        return fail(str(exc))
    print(f"wrote {written} (run '{chosen.run_id}': {len(chosen.fmus)} FMUs, "
          f"{sum(c.block is not None for c in chosen.connections)} saturated connections, "
          f"{len(chosen.references)} references)")
    return 0
