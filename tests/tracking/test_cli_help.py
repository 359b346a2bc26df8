"""Every subcommand's ``--help`` tells the truth: choices listed from the registries (filters, methods, scenarios,
a filter registered by a user included), each default printed once, none on a required option, no
"(default: None)"."""

from __future__ import annotations

import re

import pytest

import scenarios
from tracking.cli.commands import COMMANDS, main
from tracking.filters.filterpy_adapter import FilterpyEKF
from tracking.filters.registry import filter_names, register_filter, unregister_filter
from tracking.methods.registry import method_names


def help_text(command: str, capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    return capsys.readouterr().out


def option_blocks(text: str) -> dict[str, str]:
    """Option → its help, whitespace collapsed (argparse starts each option's entry with two spaces and a dash)."""
    section = text.split("\noptions:\n", 1)[1]
    blocks, name = {}, None
    for line in section.splitlines():
        m = re.match(r"  (-[-\w]+)", line)
        if m:
            name = m.group(1)
            blocks[name] = line.strip()
        elif name is not None:
            blocks[name] += " " + line.strip()
    return {k: re.sub(r"\s+", " ", v) for k, v in blocks.items()}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_each_default_is_printed_once(command, capsys):
    text = help_text(command, capsys)
    flat = re.sub(r"\s+", " ", text)
    assert "(default: None)" not in flat
    blocks = option_blocks(text)
    assert blocks, text
    usage = re.sub(r"\s+", " ", text.split("\n\n", 1)[0])
    for option, block in blocks.items():
        assert len(re.findall(r"\(default", block)) <= 1, block
        required = re.search(rf"(?<!\[){re.escape(option)}\b", usage.replace("[-h]", "")) is not None
        if required and option != "-h":
            assert "default" not in block.lower(), f"{option} is required but its help names a default: {block}"


@pytest.mark.parametrize("command", ["run", "mc"])
def test_filter_choices_come_from_the_registry(command, capsys):
    register_filter("my-user-filter", FilterpyEKF)
    try:
        block = option_blocks(help_text(command, capsys))["--filter"]
    finally:
        unregister_filter("my-user-filter")
    for name in (*filter_names(), "my-user-filter"):
        assert name in block, (name, block)
    assert "ekf or ukf" not in block


@pytest.mark.parametrize("command", ["run", "mc", "bounds"])
def test_method_and_scenario_choices_come_from_the_registries(command, capsys):
    blocks = option_blocks(help_text(command, capsys))
    for name in method_names():
        assert re.search(rf"\b{re.escape(name)}\b", blocks["--method"]), (name, blocks["--method"])
    for name in scenarios.names():
        assert name in blocks["--scenario"], (name, blocks["--scenario"])


def test_the_scenario_command_names_every_scenario_and_its_params(capsys):
    text = re.sub(r"\s+", " ", help_text("scenario", capsys))
    for name in scenarios.names():
        assert name in text
    assert "--params" in text and "--set NAME=VALUE" in text
