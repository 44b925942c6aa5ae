"""The README stays honest: its commands exist, their --help works, CI runs its test command."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks() -> list[str]:
    return re.findall(r"```[a-z]*\n(.*?)```", README, flags=re.S)


def _commands() -> set[str]:
    found = set()
    for block in _blocks():
        for line in block.splitlines():
            m = re.search(r"\bgripdesign ((?:[a-z]+-)*[a-z]+)", line)
            if m:
                found.add(m.group(1))
    for m in re.finditer(r"`gripdesign ((?:[a-z]+-)*[a-z]+)", README):
        found.add(m.group(1))
    return found


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    start = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```\n(.*?)```", start, flags=re.S)
    assert len(blocks) == 2
    install_demo, tests = (b.strip() for b in blocks)
    assert install_demo == "python3 -m pip install . && gripdesign demo"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert tests in [line.strip() for line in ci.splitlines()], "CI must run the README's test command verbatim"


@pytest.mark.parametrize("command", sorted(_commands()))
def test_every_readme_command_exists_and_has_help(command, cli_runner):
    from gripdesign.plugin.cli import app

    args = command.split() + ["--help"]
    if command == "freecad":
        args = ["freecad", "--help"]
    res = cli_runner.invoke(app, args)
    assert res.exit_code == 0, f"gripdesign {command} --help failed: {res.output}"
    assert "Usage" in res.output


def _all_commands() -> list[list[str]]:
    import typer

    from gripdesign.plugin.cli import app

    out = []

    def walk(cmd, prefix):
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, prefix + [name])
        else:
            out.append(prefix)

    walk(typer.main.get_command(app), [])
    return sorted(out)


@pytest.mark.parametrize("command", _all_commands(), ids=" ".join)
def test_every_command_help_has_an_example_and_is_in_the_readme(command, cli_runner):
    from gripdesign.plugin.cli import app

    res = cli_runner.invoke(app, command + ["--help"])
    assert res.exit_code == 0, res.output
    assert "Example" in res.output, f"gripdesign {' '.join(command)} --help has no example"
    assert f"gripdesign {' '.join(command)}" in README, f"README does not mention gripdesign {' '.join(command)}"
