"""Repository-level checks: the README's test command is the one CI runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.*?)\n```", text, flags=re.S)


def test_readme_has_two_quick_start_commands() -> None:
    cmds = _readme_commands()
    assert len(cmds) >= 2
    assert "gantry-mpc" in cmds[0]
    assert "pytest" in cmds[1]


def test_ci_runs_the_readme_test_command() -> None:
    test_cmd = _readme_commands()[1]
    pytest_part = test_cmd.split("&&")[-1].strip()
    # README runs it through .venv/bin/python; CI activates its venv and runs python.
    pytest_part = pytest_part.replace(".venv/bin/python", "python")
    ci = (ROOT / ".ci" / "run").read_text()
    assert pytest_part in ci.splitlines()
    assert 'pip install --quiet -e ".[dev]"' in ci
