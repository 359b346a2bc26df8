"""Every Python block of the README and of docs/ runs as printed, the blocks of one page in order as one script (in a
fresh process, so a page's registrations do not leak into other tests); a block that starts with ``# file: NAME.py``
is a pytest file of a user's and is run with pytest; TOML blocks parse."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```(\w+)\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _blocks(page: Path, language: str) -> list[str]:
    return [body for lang, body in BLOCK.findall(page.read_text()) if lang == language]


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "RERUN_ANALYTICS": "off"}


PYTHON_PAGES = [p for p in PAGES if _blocks(p, "python")]


def test_readme_is_a_short_front_door():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


def test_pages_with_python_exist():
    names = {p.name for p in PYTHON_PAGES}
    assert {"EXTENDING.md", "CONSISTENCY.md"} <= names


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=lambda p: p.name)
def test_python_blocks_run(page, tmp_path):
    blocks = _blocks(page, "python")
    scripts = [b for b in blocks if not b.startswith("# file: ")]
    files = [b for b in blocks if b.startswith("# file: ")]
    if scripts:
        script = tmp_path / "page.py"
        script.write_text("\n\n".join(scripts))
        out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
                             timeout=600, env=_env())
        assert out.returncode == 0, f"{page.name}: its Python blocks failed:\n{out.stdout[-2000:]}{out.stderr[-4000:]}"
    for body in files:
        name = body.splitlines()[0].removeprefix("# file: ").strip()
        assert re.fullmatch(r"test_\w+\.py", name), f"{page.name}: pytest file name {name!r}"
        (tmp_path / name).write_text(body)
        out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", name], cwd=tmp_path,
                             capture_output=True, text=True, timeout=600, env=_env())
        assert out.returncode == 0, f"{page.name}: {name} failed:\n{out.stdout[-4000:]}{out.stderr[-2000:]}"


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p, "toml")], ids=lambda p: p.name)
def test_toml_blocks_parse(page):
    tomllib = pytest.importorskip("tomllib")                  # Python >= 3.11
    for body in _blocks(page, "toml"):
        tomllib.loads(body)
