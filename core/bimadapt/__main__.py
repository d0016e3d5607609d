"""``python -m bimadapt ...``: the command line (bimadapt.cli), as the ``bimadapt`` command."""

import sys

from .cli import main

sys.exit(main())
