"""The README is what a new user reads: its contract table and commands must be current."""

from __future__ import annotations

from pathlib import Path

from craft_cli.main import build_parser
from msgs_py.contract import contract_markdown

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_readme_has_the_two_commands():
    assert "make demo" in README
    assert "make test" in README


def test_readme_contract_table_is_generated_from_the_contract():
    assert contract_markdown() in README


def test_every_documented_command_exists():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert len(sub.choices) >= 12
    for name in sub.choices:
        if name == "demo":
            continue  # run by `make demo`
        assert f"craft {name}" in README, name
