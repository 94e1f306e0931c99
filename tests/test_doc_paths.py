"""Every repository path that README.md, docs/**/*.md and the project's .py files cite exists.

A cited path is a string that starts with one of the repository's top folders (``agents/``, ``tests/``,
``docs/``, ...; preceded by nothing path-like, so ``runs/agents/x`` or a URL is not one) or a relative
markdown link. Globs (``*``), placeholders (``<name>``, ``{a,b}``, ``...``, upper-case segments such as DIR or
PATH) are not checked; a pytest node id or a line number after the path (``x.py::test_y``, ``x.py:12``) is cut off.
"""
from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TOP_FOLDERS = ("agents", "maglev_env", "tests", "benchmarks", "configs", "docs", "examples", ".ci")
PY_FOLDERS = ("agents", "maglev_env", "tests", "benchmarks", "examples")

_PATH = re.compile(r"(?<![\w./~$@-])(?:%s)/[\w./*<>{}+@-]*" % "|".join(re.escape(t) for t in TOP_FOLDERS))
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_SCHEME = re.compile(r"[a-zA-Z][a-zA-Z0-9+.-]*:")
_PLACEHOLDER = re.compile(r"[*<>{}]|\.\.\.|(?:^|/)[A-Z][A-Z0-9_]*(?:/|$)")

PENDING: set = set()   # (file, cited path) pairs known broken, each with its fix in a comment; none now


def cited_paths(text: str, markdown: bool = True) -> list[str]:
    """The repository paths ``text`` cites, as written (links as their targets, anchors cut), placeholders left out."""
    found = []
    for match in _PATH.finditer(text):
        path = match.group(0).rstrip(".")
        if not _PLACEHOLDER.search(path):
            found.append(path)
    if markdown:
        for match in _LINK.finditer(text):
            target = match.group(1).split("#")[0]
            if target and not _SCHEME.match(target) and not target.startswith("/") and not _PLACEHOLDER.search(target):
                found.append(target)
    return found


def missing_paths(path: Path) -> list[str]:
    """The paths that ``path`` cites and that do not exist: repository paths from the root, links from its folder."""
    text = path.read_text(encoding="utf-8")
    markdown = path.suffix == ".md"
    missing = []
    for cited in dict.fromkeys(cited_paths(text, markdown)):
        is_repo_path = cited.split("/")[0] in TOP_FOLDERS
        if not (REPO / cited).exists() and not (not is_repo_path and (path.parent / cited).exists()):
            missing.append(cited)
    return missing


def _sources() -> list[Path]:
    docs = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
    code = [p for top in PY_FOLDERS for p in sorted((REPO / top).rglob("*.py"))
            if "__pycache__" not in p.parts and p != Path(__file__).resolve()]  # PENDING cites the broken paths
    return docs + code


def test_every_cited_repository_path_exists():
    broken = []
    for source in _sources():
        name = source.relative_to(REPO).as_posix()
        broken += [f"{name}: {cited}" for cited in missing_paths(source) if (name, cited) not in PENDING]
    assert broken == []


def test_the_checker_finds_a_made_up_path(tmp_path):
    made_up = "agents/" + "no_such_room/nowhere.py"  # split: the scan of this file must not see it
    doc = tmp_path / "doc.md"
    doc.write_text(f"See `{made_up}` and [the page](no_such_page.md#top), beside `agents/cli/parser.py`.\n")
    assert missing_paths(doc) == [made_up, "no_such_page.md"]


def test_placeholders_globs_node_ids_and_line_numbers():
    text = ("`agents/pretrained/distilled_*` `docs/<name>.md` `agents/.../x.py` `configs/{a,b}.yaml` "
            "`tests/DIR/x.py` `runs/agents/x.py` https://example.org/tests/x.py "
            "`tests/test_examples.py::test_one` `agents/cli/parser.py:12`, see docs/model.md. [web](https://x.org/a.md)")
    assert cited_paths(text) == ["tests/test_examples.py", "agents/cli/parser.py", "docs/model.md"]
