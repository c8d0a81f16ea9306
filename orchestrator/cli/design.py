"""`eyecosim design --preset paper|identified [--out DIR]`: run the design pipeline, print a table."""
from __future__ import annotations

import argparse
from pathlib import Path

from controller_fmu.names import PRESETS
from fmibuild.paths import designs_dir

__all__ = ["add_arguments", "run", "format_table"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the `design` subcommand."""
    parser.add_argument("--preset", choices=PRESETS, default=PRESETS[0],
                        help="design problem: the paper's printed models or ours identified from the robot FMU")
    parser.add_argument("--out", default=str(designs_dir()), metavar="DIR",
                        help="root folder; specs go to DIR/<preset>/ (default: $EYECOSIM_DESIGNS_DIR, else ./designs, "
                             "else the checkout's designs/, where `eyecosim build` reads them; now %(default)s)")
    parser.add_argument("--tune-alpha", action="store_true",
                        help="choose the control weight alpha per channel by co-simulating the 16 robots under "
                             "the smallest command limit of scenarios/paper.toml with its step: the smallest RP mu "
                             "on the alpha ladder whose MuReduced command stays within the limit (needs the plant "
                             "FMU: eyecosim build)")
    parser.add_argument("--alpha-factors", type=_factors, default=None, metavar="F,F,...",
                        help="the alpha ladder as multiples of the preset's alpha (default 1,1.5,2,2.5)")
    parser.add_argument("--max-clipped", type=float, default=0.0, metavar="SHARE",
                        help="with --tune-alpha: admit a rung whose largest share of clipped samples is at most "
                             "SHARE (default 0: the command stays within the limit)")


def _factors(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers; got {text!r}") from None


def format_table(summary: dict) -> str:
    """A short per-channel table of the summary: gamma, mu history, orders, RP mu of each controller."""
    lines = [f"design preset {summary['preset']!r}"]
    for name, ch in summary["channels"].items():
        paper = ch["paper"]
        history = " -> ".join(f"{v:.4f}" for v in ch["mu"]["history"])
        lines.append(f"channel {name}:")
        lines.append(f"  H-inf gamma        {ch['hinf']['gamma']:.4f}   (paper {paper['gamma']})   ||WT|| {ch['hinf']['wt_peak']:.3f}")
        lines.append(f"  D-K peak mu        {history}   (paper -> {paper['mu_final']})")
        lines.append(f"  orders             full {ch['mu']['order_full']} (paper {paper['order_full']}), reduced {ch['mu']['order_reduced']}")
        lines.append(f"  alpha (W_u)        {ch['mu']['alpha']:.4g}")
        lines.append("  RP peak mu (a=%.2f) " % ch["mu"]["a"] + "  ".join(
            f"{k} {v:.3f}{'' if ch['stable_with_all_models'][k] else ' (unstable!)'}" for k, v in ch["rp_peak_mu"].items()))
        if "rp_peak_mu_sampled" in ch:
            sampled_ok = ch.get("stable_with_all_models_sampled", {})
            lines.append("  RP peak mu, 1 kHz  " + "  ".join(
                f"{k} {v:.3f}{'' if sampled_ok.get(k, True) else ' (unstable!)'}"
                for k, v in ch["rp_peak_mu_sampled"].items()))
        for note in ch["printed"]["notes"]:
            lines.append(f"  note: {note}")
    seconds = summary["created"]["stage_seconds"]
    lines.append(f"total {seconds.get('total', 0.0):.1f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Design the preset and print its table; returns the exit code (1 on a synthesis error)."""
    import sys

    from controller_fmu.problem import SynthesisError
    from orchestrator.results.output_folder import OutputFolder, OutputFolderError
    from orchestrator.study.alpha import ladder_table
    from orchestrator.study.presets import design_preset, tune_alpha_preset

    try:
        # --out checked and DIR/<preset> locked before the design starts; the design swaps in the
        # finished folder itself (controller_fmu.design.write_design)
        with OutputFolder(Path(args.out) / args.preset, "design", names=("*.json",)):
            if getattr(args, "tune_alpha", False):  # a Namespace built by hand may lack the options
                summary = tune_alpha_preset(args.preset, args.out, factors=getattr(args, "alpha_factors", None),
                                            max_clipped=getattr(args, "max_clipped", 0.0))
            else:
                summary = design_preset(args.preset, args.out)
    except OutputFolderError as exc:
        print(f"eyecosim design: {exc}", file=sys.stderr)
        return 1
    except SynthesisError as exc:
        print(f"eyecosim design: {exc}", file=sys.stderr)
        return 1
    print(format_table(summary))
    if "alpha_tuning" in summary:
        print(ladder_table(summary["alpha_tuning"]))
    print(f"wrote {args.out}/{args.preset}/ ({', '.join(summary['controllers'])}, summary.json)")
    return 0
