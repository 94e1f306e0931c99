"""``maglev --help`` and every command's help are plain text: no reST/markdown markup, every command described."""
from __future__ import annotations

import argparse
import re

import pytest

from agents.cli.main import main
from agents.cli.parser import build_parser

MARKUP = re.compile(r"``|:class:|:func:|:mod:|\*\*[A-Za-z][^*]*\*\*|`[^`]+`")  # 2**31 is not bold


def _helps(parser: argparse.ArgumentParser):
    yield parser.prog, parser.description or ""
    for action in parser._actions:
        yield f"{parser.prog} {'/'.join(action.option_strings) or action.dest}", action.help or ""
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                yield f"{parser.prog} {choice.dest}", choice.help or ""
            for sub in action.choices.values():
                yield from _helps(sub)


def test_no_help_text_has_markup():
    bad = [(where, text) for where, text in _helps(build_parser()) if MARKUP.search(text)]
    assert bad == []


@pytest.mark.parametrize("command", ["sweep", "benchmark", "evaluate"])
def test_command_help_opens_with_its_description(command, capsys):
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.split("\n\n")[1].strip()[:1].isupper() and "``" not in out
    top = (main(["--help"]), capsys.readouterr().out)[1]
    assert "``" not in top and re.search(rf"\n\s+{command}\s+\S", top)


@pytest.mark.parametrize("command", ["train", "sweep"])
def test_config_help_names_the_real_default_configs(command, capsys):
    from agents.training.config import DEFAULT_CONFIGS

    argv = [command, "--help"]
    assert main(argv) == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    assert "<algo>.yaml" not in out
    for algo, name in DEFAULT_CONFIGS.items():
        assert f"{algo} maglev_env/configs/{name}" in out
