"""The `eyecosim` command line: one subcommand per job, each in its own module.

Every subcommand module exposes ``add_arguments(parser)`` and ``run(args) -> int``; only the module of
the subcommand given is imported, so that ``eyecosim --help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ["main", "COMMANDS", "unrecognized"]

# (name, module, one-line help). The order is the order of ``eyecosim --help``.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("build", "orchestrator.cli.build", "build the FMUs (robot, controllers, saturation) into fmus/"),
    ("design", "orchestrator.cli.design", "design the controllers of a preset into designs/<preset>/"),
    ("run", "orchestrator.cli.run", "co-simulate one scenario (every sweep axis at its first value)"),
    ("sweep", "orchestrator.cli.sweep", "co-simulate every run of a scenario's sweep"),
    ("reproduce", "orchestrator.cli.reproduce", "reproduce the paper end to end and write the report"),
    ("validate", "orchestrator.cli.validate", "check FMUs (FMPy's validate_fmu plus our own rules)"),
    ("export-ssp", "orchestrator.cli.export_ssp", "write a scenario as an SSP 1.0 archive"),
    ("export", "orchestrator.cli.export", "export a finished sweep's results as MAT and/or per-run CSV files"),
)


def _parser(wanted: str | None = None) -> argparse.ArgumentParser:
    """The parser. Only the subcommand ``wanted`` (the one on the command line) imports its module and
    gets its arguments, so ``eyecosim --help`` and each command load only what they use."""
    parser = argparse.ArgumentParser(
        prog="eyecosim",
        description="Robust control of the ARAS-Diamond eye-surgery robot as FMI co-simulation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        cmd = sub.add_parser(name, help=help_text, description=help_text)
        if name == wanted:
            module = importlib.import_module(module_name)
            module.add_arguments(cmd)
            cmd.set_defaults(execute=module.run, parser=cmd)
    return parser


def unrecognized(unknown: list[str], parser: argparse.ArgumentParser) -> str:
    """The error for arguments ``parser`` does not know, with the closest option of it for each
    unknown option (``--otu`` -> ``--out``)."""
    import difflib

    options = [option for action in parser._actions for option in action.option_strings if option.startswith("--")]
    hints = {}  # unknown option -> the closest known one
    for word in unknown:
        option = word.split("=", 1)[0]
        close = difflib.get_close_matches(option, options, n=1, cutoff=0.6) if option.startswith("-") else []
        if close:
            hints[option] = close[0]
    if len(hints) == 1:
        hint = f" (did you mean {next(iter(hints.values()))}?)"
    else:
        hint = f" (did you mean {', '.join(f'{known} for {typed}' for typed, known in hints.items())}?)" if hints else ""
    return f"unrecognized arguments: {' '.join(unknown)}{hint}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    wanted = next((arg for arg in argv if not arg.startswith("-")), None)  # the only positional: COMMAND
    parser = _parser(wanted)
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # the subcommand's usage and the closest of its options, as for a misspelled run id
        command_parser = getattr(args, "parser", None) or parser
        command_parser.error(unrecognized(unknown, command_parser))
    if not getattr(args, "execute", None):
        parser.print_help()
        return 2
    return int(args.execute(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
