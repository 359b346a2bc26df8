"""``python -m tracking.cli``: the ``vlp-track`` command."""

import sys

from tracking.cli.main import main

sys.exit(main())
