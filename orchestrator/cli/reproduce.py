"""``eyecosim reproduce [--out DIR]``: arguments -> `orchestrator.study.reproduce.reproduce` (the paper
end to end, and its report; everything under DIR, which a failed or interrupted run leaves as it was).

Then, only if the default FMU folder (`fmibuild.paths.fmu_dir`) holds no FMU yet, the first preset's
FMUs (DIR/fmus/<preset>/) are linked there (`fmibuild.paths.adopt_fmus`), so that `run`, `validate` and
`export-ssp` find them without --fmu-dir; an existing build is never replaced.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fmibuild.paths import adopt_fmus
from orchestrator.study.reproduce import LARGE_STEP_SCENARIO, PAPER_SCENARIO, PRESETS, SETTLED_SCENARIO

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the `reproduce` subcommand."""
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="where everything goes: DIR/fmus, DIR/designs, DIR/sweep, DIR/report (default: results)")
    parser.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                        help="worker processes for the sweeps (default: one per core)")
    parser.add_argument("--presets", nargs="+", choices=PRESETS, default=list(PRESETS),
                        help="design presets to reproduce (default: both)")
    parser.add_argument("--scenario", default=str(PAPER_SCENARIO), metavar="TOML",
                        help="the sweep scenario (default: scenarios/paper.toml)")
    parser.add_argument("--settled-scenario", default=str(SETTLED_SCENARIO), metavar="TOML",
                        help="the same study with every robot first at rest, run with the first preset's "
                             "controllers (default: scenarios/paper_settled.toml)")
    parser.add_argument("--large-step-scenario", default=str(LARGE_STEP_SCENARIO), metavar="TOML",
                        help="the study from rest with the largest steps the workspace allows, run with the first "
                             "preset's controllers (default: scenarios/paper_large_step.toml)")
    parser.add_argument("--tune-alpha", action="store_true",
                        help="design each preset with alpha chosen per channel by co-simulating the 16 robots "
                             "under the command limit (as eyecosim design --tune-alpha); the ladder goes in the report")


def run(args: argparse.Namespace) -> int:
    """Execute ``eyecosim reproduce``."""
    if args.jobs is not None and args.jobs < 1:
        args.parser.error(f"-j/--jobs {args.jobs}; expected an integer >= 1")
    from orchestrator.study.reproduce import ReproduceError, reproduce

    try:
        index = reproduce(Path(args.out), presets=tuple(args.presets), jobs=args.jobs, scenario=Path(args.scenario),
                          settled_scenario=Path(args.settled_scenario),
                          large_step_scenario=Path(args.large_step_scenario), tune_alpha=args.tune_alpha)
    except ReproduceError as exc:
        print(f"eyecosim reproduce: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\neyecosim reproduce: interrupted; '{args.out}' is unchanged", file=sys.stderr)
        return 130
    adopted = adopt_fmus(Path(args.out) / "fmus" / args.presets[0])
    if adopted is not None:
        print(f"eyecosim reproduce: the {args.presets[0]} FMUs are now the default ones, linked into {adopted}/",
              file=sys.stderr)
    print(index)
    return 0
