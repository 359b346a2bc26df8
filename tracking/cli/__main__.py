"""``python -m tracking.cli``: the ``vlp-track`` command."""

from tracking.cli.main import entry

entry()
