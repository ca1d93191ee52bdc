"""The README and docs/ as a reader meets them: the README's size, every link, and every Python
block printing what the page shows it prints."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
README_MAX_BYTES = 12 * 1024
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = page.read_text()
    found = {slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, flags=re.M)}
    return found | set(re.findall(r'<a id="([^"]+)"', text))


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


def expected_output(block: str) -> list[str]:
    """The comment lines right after a print (and after each other): what the block prints."""
    out, after_print = [], False
    for line in block.splitlines():
        stripped = line.strip()
        if after_print and stripped.startswith("# "):
            out.append(stripped[2:])
            continue
        after_print = "print(" in line
    return out


def same_output(got: str, want: str) -> bool:
    """Equal as text apart from the numbers, which agree to the printed digits (a last-digit
    change across BLAS builds is allowed)."""
    if NUMBER.sub("#", got) != NUMBER.sub("#", want):
        return False
    for a, b in zip(NUMBER.findall(got), NUMBER.findall(want)):
        step = 10.0 ** -len(b.split(".")[1].split("e")[0]) if "." in b else 1.0
        if abs(float(a) - float(b)) > max(2 * step, 2e-3 * abs(float(b))):
            return False
    return True


def test_the_readme_fits_in_12_kb():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes; move detail into docs/"


def test_the_readme_links_every_docs_page():
    text = (ROOT / "README.md").read_text()
    linked = {(ROOT / m).resolve() for m in (u.split("#")[0] for u in LINK.findall(text)) if m}
    missing = [p.relative_to(ROOT) for p in PAGES[1:] if p.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_and_anchor_resolves(page):
    broken = []
    for url in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", url):
            continue  # a web address
        path, _, anchor = url.partition("#")
        target = (page.parent / path).resolve() if path else page
        if not target.exists():
            broken.append(url)
        elif anchor and target.suffix == ".md" and anchor not in anchors(target):
            broken.append(url)
    assert not broken, f"{page.name}: broken links {broken}"


def test_no_page_cites_a_path_outside_the_repository():
    for page in PAGES:
        for line in page.read_text().splitlines():
            assert "../shared" not in line, f"{page.name}: {line}"


@pytest.mark.parametrize("page", [p for p in PAGES if python_blocks(p)], ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_print_what_the_page_shows(page):
    namespace: dict = {}
    for block in python_blocks(page):  # in order, sharing names, as a reader pastes them
        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            exec(compile(block, f"{page.name} block", "exec"), namespace)
        want = expected_output(block)
        got = stdout.getvalue().splitlines()
        assert len(got) == len(want) and all(map(same_output, got, want)), (block, got, want)


def shell_commands(page: Path) -> list[str]:
    """The ``zennet ...`` lines of a page's bash blocks, comments dropped."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", page.read_text(), flags=re.S):
        for line in block.splitlines():
            line = line.split(" #")[0].strip()
            for part in line.split("&&"):
                if part.strip().startswith("zennet "):
                    out.append(part.strip())
    return out


@pytest.mark.parametrize("page", [p for p in PAGES if shell_commands(p)], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_zennet_command_shown_parses(page):
    import shlex

    from agents.cli import build_parser

    for command in shell_commands(page):
        argv = shlex.split(command)[1:]
        if any(mark in command for mark in ("|", "[", "...")):
            continue  # a synopsis listing alternatives and options, not a command
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{page.name}: `{command}` does not parse (exit {exc.code})")
        for name in ("config", "run"):
            path = getattr(args, name, None)
            if path and not path.startswith(("runs/", "sweep", "RUN", "DIR")) and "/" in path:
                assert (ROOT / path).exists(), f"{page.name}: `{command}` names a missing {path}"
