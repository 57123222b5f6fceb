"""The README stays a front door: the two set-up commands (CI runs the second), a line per command, live links."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _setup_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", section, flags=re.S)


def test_readme_has_exactly_two_setup_commands():
    commands = _setup_commands()
    assert len(commands) == 2
    assert "studio run" in commands[0]
    assert "pytest" in commands[1] and "chromium" in commands[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert _setup_commands()[1] in ci


# --- the README stays a front door: short, one line per command, headline figures with their commands ------

MAX_README_LINES = 200
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _readme() -> str:
    return (ROOT / "README.md").read_text(encoding="utf-8")


def _section(text: str, heading: str) -> str:
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def _registered_subcommands() -> set[str]:
    import argparse

    from studio.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return set(sub.choices)


def test_readme_is_short():
    assert len(_readme().splitlines()) <= MAX_README_LINES


def test_the_command_table_has_one_line_per_registered_subcommand():
    rows = re.findall(r"^\| `studio ([a-z-]+)[ `]", _section(_readme(), "Using it"), flags=re.M)
    assert sorted(rows) == sorted(_registered_subcommands())  # each once, none missing, none extra


def test_every_headline_figure_names_an_existing_benchmark_that_docs_figures_explains():
    rows = [r for r in _section(_readme(), "Figures").splitlines() if r.startswith("| ") and "---" not in r][1:]
    figures_doc = (ROOT / "docs" / "figures.md").read_text(encoding="utf-8")
    assert len(rows) >= 5
    for row in rows:
        command = re.search(r"`(python (benchmarks/[a-z0-9_]+\.py)[^`]*)`", row)
        assert command, f"a headline figure without its command: {row}"
        assert (ROOT / command.group(2)).is_file(), command.group(2)
        assert command.group(1) in figures_doc, f"docs/figures.md does not explain {command.group(1)}"


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _prose(text: str) -> str:
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)  # links in code blocks are code, not links


def _anchors(path: Path) -> set[str]:
    headings = re.findall(r"^#+ (.*)$", _prose(path.read_text(encoding="utf-8")), flags=re.M)
    return {_slug(h) for h in headings}


def test_every_relative_link_in_readme_and_docs_resolves():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in LINK.findall(_prose(page.read_text(encoding="utf-8"))):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto: are not files here
            file_part, _, anchor = target.partition("#")
            linked = (page.parent / file_part).resolve() if file_part else page
            if not linked.exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
            elif anchor and linked.suffix == ".md" and anchor not in _anchors(linked):
                broken.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert broken == []
