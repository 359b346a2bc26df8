"""``python -m tracking.cli``: the ``vlp-track`` command."""

from tracking.cli import entry

entry()
