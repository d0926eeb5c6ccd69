"""Every help screen: an example per command that parses, and every default stated."""

from __future__ import annotations

import argparse
import shlex

import pytest

from cdci_gen.cli import COMMANDS, build_parser, main


def subparsers() -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_each_help_screen_prints_and_ends_with_examples(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"] if command else ["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    examples = text[text.index("\nexamples:\n"):]
    assert f"  cdci-gen {command or ''}".rstrip() in examples


@pytest.mark.parametrize("command", COMMANDS)
def test_each_example_is_a_command_line_the_parser_takes(command):
    import importlib

    module = importlib.import_module(COMMANDS[command])
    assert module.EXAMPLES
    for line, _what in module.EXAMPLES:
        words = shlex.split(line.replace("\\\n", " "))
        assert words[:2] == ["cdci-gen", command]
        build_parser().parse_args(words[1:])


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_states_its_default(command):
    for action in subparsers()[command]._actions:
        if not action.option_strings or action.help == argparse.SUPPRESS or action.required:
            continue
        if isinstance(action, argparse._HelpAction):
            continue
        assert "default" in (action.help or ""), f"{command} {action.option_strings[0]}"


def test_generate_lists_the_registrys_strategies():
    from cdci_gen.analysis.strategies.registry import METHODS, ORDER
    from cdci_gen.cli import generate

    assert generate.DEFAULT_METHODS == ORDER
    assert set(generate.METHODS) == set(METHODS)


def test_models_says_what_no_scenario_means(tmp_path, monkeypatch):
    import cdci_gen.builtin
    from cdci_gen.cli import models

    plain = tmp_path / "plain.py"
    plain.write_text("import sympy as sp\nfrom cdci_gen import Model\nx = sp.Symbol('x')\n"
                     "model = Model(name='plain', states=[x], rhs=[-x])\n")
    monkeypatch.setattr(cdci_gen.builtin, "model_file", lambda name: plain)
    assert "  sensors:    (no scenario: generate only; observe and coverage need one)" in (
        models.describe("plain")
    )
