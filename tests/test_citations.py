"""What the documentation cites exists: every ``*.py`` path and every dotted name of the project
(``tracking.filters.run.run_filter``) in a docstring, a comment or a Markdown file names a file of the repository,
a module, or an attribute of a module; a module that was renamed or removed leaves no citation behind."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("measurement", "scenarios", "tracking")
SOURCE_DIRS = PACKAGES + ("tests", "tools")

PY_PATH = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.py)\b")
"""A cited file: ``robot_run.py``, ``tracking/filters/run.py``."""

DOTTED = re.compile(r"\b((?:" + "|".join(PACKAGES) + r")(?:\.\w+)+)")
"""A cited module or attribute: ``tracking.studies.results.RunResult``."""


def _files() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    return [f for f in out if (ROOT / f).exists()]


FILES = _files()
NAMES = {Path(f).name for f in FILES}
TOP = {f.split("/")[0] for f in FILES}


def _texts(path: str):
    """The prose of a file: docstrings and comments of a Python file, all of a Markdown file."""
    text = (ROOT / path).read_text()
    if path.endswith(".md"):
        yield text
        return
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                yield doc
    for line in text.splitlines():
        if "#" in line:
            yield line[line.index("#"):]


def _cites_a_file(cited: str) -> bool:
    if "/" not in cited:
        return cited in NAMES
    if cited.split("/")[0] not in TOP:
        return True                          # a file of another package (filterpy/__init__.py): not ours to check
    return cited in FILES or any(f.endswith("/" + cited) for f in FILES)


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        base = "/".join(parts[:k])
        if base + ".py" in FILES or base + "/__init__.py" in FILES:
            break
    else:
        return False
    obj = importlib.import_module(".".join(parts[:k]))
    for name in parts[k:]:
        if not hasattr(obj, name):
            return False
        obj = getattr(obj, name)
    return True


DECLARED = re.compile(r"# file: ((?:[\w-]+/)*[\w-]+\.py)\b")
"""A Markdown block that is a file of its own (``# file: test_my_filter.py``, run by ``tests/test_docs.py``)."""


def _placeholder(cited: str) -> bool:
    """A name that stands for any file (``NAME.py``)."""
    stem = Path(cited).stem
    return stem.isupper()


def missing_citations(paths) -> list[str]:
    bad = set()
    for path in paths:
        declared = set(DECLARED.findall((ROOT / path).read_text()))
        for text in _texts(path):
            bad.update(f"{path}: {c}" for c in PY_PATH.findall(text)
                       if c not in declared and not _placeholder(c) and not _cites_a_file(c))
            bad.update(f"{path}: {c}" for c in DOTTED.findall(text) if not _resolves(c))
    return sorted(bad)


CITING = [f for f in FILES if (f.endswith(".py") and f.split("/")[0] in SOURCE_DIRS) or f.endswith(".md")]


def test_every_cited_module_exists():
    bad = missing_citations(CITING)
    assert not bad, "citations of modules, files or names that do not exist:\n" + "\n".join(bad)


@pytest.mark.parametrize("text,found", [("see ``vehicle_pipeline_v0.py``", False), ("see ``config.py``", True),
                                        ("see ``tracking/studies/robot_run.py``", True),
                                        ("(:mod:`tracking.filters.adapter`)", False),
                                        ("(:func:`tracking.filters.run.run_filter`)", True),
                                        ("(:class:`tracking.studies.config.RunResult`)", False),
                                        ("```python\n# file: test_mine.py\n```\nrun test_mine.py", True)])
def test_the_check_finds_a_stale_citation(tmp_path, monkeypatch, text, found):
    (tmp_path / "note.md").write_text(text)
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    assert (missing_citations(["note.md"]) == []) == found
