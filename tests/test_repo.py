"""Repository-level checks of the documentation.

The README's test command is the one CI runs; the README's code snippet runs and its first
command is nominal; every relative path or link in a Markdown file exists; the status lists of
the READMEs name every `controller.Status`.
"""

from __future__ import annotations

import re
import subprocess
import unicodedata
from pathlib import Path

import pytest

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


# ------------------------------------------------------------------ the README's snippet
def _readme_snippet() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"^## Using the pieces\n\n```python\n(.*?)\n```", text, flags=re.S | re.M)
    assert m, "README.md: no ```python block right under '## Using the pieces'"
    return m.group(1)


def test_readme_snippet_first_step_is_ok_and_within_the_limits() -> None:
    from controller import Command, Status

    ns: dict[str, object] = {}
    exec(compile(_readme_snippet(), "README.md:Using the pieces", "exec"), ns)  # noqa: S102
    cmd, mpc = ns["cmd"], ns["mpc"]
    assert isinstance(cmd, Command)
    # a measurement consistent with the landing point: no outlier, no flag beyond the
    # estimator's first initialisation
    assert cmd.status is Status.OK, (cmd.status, cmd.flags)
    assert not cmd.fallback
    hoist = mpc.config.hoist
    dt = mpc.config.dt_s
    u = cmd.hoist_speed_ref_m_s
    assert -hoist.max_lowering_speed_m_s <= u <= hoist.max_hoisting_speed_m_s
    # from the measured speed (0) and no previous change: acceleration and jerk limits
    assert abs(u - 0.0) <= hoist.max_acceleration_m_s2 * dt + 1e-12
    assert abs(u - 0.0) <= hoist.max_jerk_m_s3 * dt**2 + 1e-12
    assert u < 0.0  # 10 m above the deck: it starts lowering


# ------------------------------------------------------------------ paths and links
_FENCE = re.compile(r"^```.*?^```", flags=re.S | re.M)
_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`\n]+)`")
# a path-like code span: segments of word characters, dots and hyphens joined by "/", the last
# one with a file extension, or ending in "/"; units such as `m/s` or `1/s` have no extension.
# Any absolute path (`/usr/...`, `~/...`) is one too.
_PATHLIKE = re.compile(
    r"^(?:/|\.{1,2}/)?(?:[\w.-]+/)+(?:[\w-]+\.[A-Za-z]\w*)?$|^(?:/|~/)[\w.-]+(?:/[\w.-]*)*$"
)
_SCHEMES = ("http://", "https://", "mailto:", "opc.tcp://", "tcp://", "file://")


def _markdown_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split()
        files = [ROOT / f for f in out]
    except (OSError, subprocess.CalledProcessError):
        files = [
            p
            for p in ROOT.rglob("*.md")
            if not any(part.startswith(".") or part == "out" for part in p.relative_to(ROOT).parts)
        ]
    assert files
    return sorted(files)


def _slug(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading."""
    # GitHub: lower case, keep word characters (letters, marks, numbers, "_"), "-" and " ",
    # then spaces to hyphens
    text = heading.strip().lower()
    text = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LMN")
    return text.replace(" ", "-")


def _anchors(md: Path) -> set[str]:
    text = _FENCE.sub("", md.read_text())
    seen: dict[str, int] = {}
    out = set()
    for line in text.splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        s = _slug(m.group(1))
        k = seen.get(s, 0)
        seen[s] = k + 1
        out.add(s if k == 0 else f"{s}-{k}")
    return out


def _is_ignored(rel: str) -> bool:
    """Paths git ignores are outputs a command writes (``out/...``), not repository files."""
    try:
        r = subprocess.run(["git", "check-ignore", "-q", rel], cwd=ROOT, capture_output=True)
    except OSError:
        return False
    return r.returncode == 0


def _check_target(md: Path, target: str) -> str | None:
    """None if ``target`` (relative to the file or to the repository root) exists."""
    path, _, anchor = target.partition("#")
    if path.startswith(("/", "~")):
        return f"{target}: an absolute path (a path on one machine)"
    if not path:
        dest = md
    else:
        candidates = [(md.parent / path).resolve(), (ROOT / path).resolve()]
        inside = [c for c in candidates if c == ROOT or ROOT in c.parents]
        existing = [c for c in inside if c.exists()]
        if not existing:
            if not inside:
                return f"{target}: outside the repository"
            if _is_ignored(path):
                return None
            return f"{target}: no such file in the repository"
        dest = existing[0]
    if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
        return f"{target}: no heading with the anchor #{anchor} in {dest.relative_to(ROOT)}"
    return None


def _targets(md: Path) -> list[str]:
    text = _FENCE.sub("", md.read_text())
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    found = []
    for m in _LINK.finditer(text):
        target = m.group(1) or m.group(2)
        if not target.startswith(_SCHEMES):
            found.append(target)
    for m in _CODE.finditer(_LINK.sub("", text)):
        span = m.group(1).strip()
        if span.startswith(_SCHEMES) or "://" in span:
            continue
        if _PATHLIKE.match(span):
            found.append(span)
    return found


def test_the_path_check_finds_what_it_should() -> None:
    assert _PATHLIKE.match("ship_model/shipfile.py")
    assert _PATHLIKE.match("../shared/DESIGN.md")
    assert _PATHLIKE.match("/opt/venv")
    assert _PATHLIKE.match("~/data/ship.toml")
    assert _PATHLIKE.match("sim/scenarios/")
    for unit in ("m/s", "1/s", "rad/s", "kg/m^3", "N*m", "t*m", "landing/optimal"):
        assert not _PATHLIKE.match(unit), unit
    assert _slug("2. The QP") == "2-the-qp"
    assert _slug("Move blocking (optional: `solver.daqp_move_blocks`)") == (
        "move-blocking-optional-solverdaqp_move_blocks"
    )
    readme = ROOT / "README.md"
    assert _check_target(readme, "../shared/DESIGN.md") is not None
    assert _check_target(readme, "/opt/venv") is not None
    assert _check_target(readme, "controller/README.md#no-such-heading") is not None
    assert _check_target(readme, "controller/README.md") is None


@pytest.mark.parametrize("md", _markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_path_and_link_in_the_markdown_exists(md: Path) -> None:
    bad = [msg for t in _targets(md) if (msg := _check_target(md, t)) is not None]
    assert not bad, f"{md.relative_to(ROOT)}: " + "; ".join(bad)


# ------------------------------------------------------------------ status lists
def test_controller_readme_status_order_names_every_status() -> None:
    from controller import Status

    text = (ROOT / "controller" / "README.md").read_text()
    m = re.search(r"`Command\.status` is the most severe[^:]*:(.*?)`OK`", text, flags=re.S)
    assert m, "controller/README.md: the status order ('`Command.status` is the most severe')"
    named = re.findall(r"`([A-Z_]+)`", m.group(1)) + ["OK"]
    assert sorted(named) == sorted(s.name for s in Status), named
    assert len(named) == len(set(named))


def test_gateway_readme_status_list_names_every_status_with_its_value() -> None:
    from controller import Status

    text = (ROOT / "gateway" / "README.md").read_text()
    m = re.search(r"`Command\.status`:(.*?)\.\s*`Command\.flags`", text, flags=re.S)
    assert m, "gateway/README.md: the list after '`Command.status`:'"
    pairs = re.findall(r"(\d+)\s+([A-Z_]+)", m.group(1))
    assert {int(v): name for v, name in pairs} == {int(s): s.name for s in Status}
    assert len(pairs) == len(Status)
