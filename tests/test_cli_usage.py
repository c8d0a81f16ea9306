"""Usage errors of the command line (issue 17, item 7): a misspelled option prints the subcommand's usage
with the closest option, as a misspelled run id does; `run --run` names the column `run`; the README's
`--out` of `run` and `export-ssp` agrees with `--help`."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from orchestrator.cli.main import _parser, main

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("argv, usage, hint", [
    (["run", "scenarios/paper.toml", "--otu", "x"], "usage: eyecosim run ", "(did you mean --out?)"),
    (["sweep", "scenarios/paper.toml", "--schedular", "tcp://h:1"], "usage: eyecosim sweep ",
     "(did you mean --scheduler?)"),
    (["export-ssp", "scenarios/paper.toml", "--rnu", "x"], "usage: eyecosim export-ssp ", "(did you mean --run?)"),
    (["validate", "--max-fmu-bites", "1G"], "usage: eyecosim validate ", "(did you mean --max-fmu-bytes?)"),
    (["sweep", "scenarios/paper.toml", "--otu", "x", "--freshh"], "usage: eyecosim sweep ",
     "(did you mean --out for --otu, --fresh for --freshh?)"),
])
def test_a_misspelled_option_prints_the_subcommands_usage_and_the_closest_option(argv, usage, hint, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.startswith(usage), err
    assert f"eyecosim {argv[0]}: error: unrecognized arguments: " in err and err.rstrip().endswith(hint), err


def test_an_unknown_word_without_a_close_option_is_named_without_a_guess(capsys):
    with pytest.raises(SystemExit):
        main(["validate", "--zzzz"])
    assert capsys.readouterr().err.rstrip().endswith("error: unrecognized arguments: --zzzz")


def test_run_help_names_the_column_run():
    help_text = " ".join(_parser("run")._subparsers._group_actions[0].choices["run"].format_help().split())
    assert "(column run)" in help_text and "run_id" not in help_text


def _usage(command: str) -> str:
    return " ".join(_parser(command)._subparsers._group_actions[0].choices[command].format_usage().split())


@pytest.mark.parametrize("command", ["run", "export-ssp"])
def test_the_readmes_out_agrees_with_help(command):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    [row] = [line for line in readme.splitlines() if line.startswith(f"| `eyecosim {command} ")]
    written = re.search(r"(\[?)--out ([A-Za-z.]+)(\]?)", row.split("|")[1])
    assert written, row
    in_help = re.search(r"(\[?)--out ([A-Za-z.]+)(\]?)", _usage(command))
    assert written.groups() == in_help.groups(), (row, _usage(command))
