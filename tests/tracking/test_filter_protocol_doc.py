"""docs/FILTER_PROTOCOL.md: its minimal filter runs as printed, and the refusals it quotes are the probe's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tracking.errors import FilterProtocolError
from tracking.filters.probe import probe_filter
from tracking.filters.registry import filter_names, unregister_filter

PAGE = Path(__file__).resolve().parents[2] / "docs" / "FILTER_PROTOCOL.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)


def test_the_minimal_filter_of_the_page_runs(capsys):
    blocks = python_blocks()
    assert len(blocks) == 1
    exec(compile(blocks[0], str(PAGE), "exec"), {"__name__": "filter_protocol_page"})
    out = capsys.readouterr().out
    match = re.search(r"RMSE x11 ([0-9.]+) m, partial updates (\d+)", out)
    assert match, out
    assert 0 < float(match.group(1)) < 1.0 and int(match.group(2)) > 0   # dropouts made it use mask=
    assert "minimal-ekf" not in filter_names()


def test_the_quoted_messages_are_the_probes(monkeypatch):
    ns = {"__name__": "filter_protocol_page"}
    # the page's filter without S, and without mask=
    code = python_blocks()[0].split("register_filter(")[0]
    exec(compile(code, str(PAGE), "exec"), ns)
    ekf = ns["MinimalEKF"]

    class NoS(ekf):
        def update(self, z, R=None, mask=None, offset=None):
            super().update(z, R=R, mask=mask, offset=offset)
            del self.S

    class NoMask(ekf):
        def update(self, z, R=None):
            super().update(z, R=R)

    text = PAGE.read_text()
    ns["register_filter"]("no-s", NoS)
    ns["register_filter"]("no-mask", NoMask)
    try:
        for name, needs in (("no-s", {}), ("no-mask", {"needs_mask": "method aoa1"})):
            with pytest.raises(FilterProtocolError) as info:
                probe_filter(name, **needs)
            assert f"vlp-track run: error: {info.value}" in text
    finally:
        unregister_filter("no-s")
        unregister_filter("no-mask")
