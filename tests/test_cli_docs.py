"""docs/CLI.md is generated from the `mckibben` parser; it must match the parser as it is."""

from mckibben_env.experiments import cli_docs
from mckibben_env.experiments.cli import build_parser


def test_the_cli_page_matches_the_parser():
    assert cli_docs.PAGE.read_text() == cli_docs.markdown(), (
        "docs/CLI.md is stale: run python -m mckibben_env.experiments.cli_docs"
    )


def test_the_cli_page_names_every_command_and_option():
    page = cli_docs.PAGE.read_text()
    parser = build_parser()
    subparsers = next(action for action in parser._actions if hasattr(action, "choices") and action.choices)
    assert subparsers.choices
    for name, command in subparsers.choices.items():
        assert f"## `mckibben {name}`" in page
        for action in command._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}`" in page, (name, flag)
