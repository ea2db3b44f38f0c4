"""``python -m impactgen`` runs the command line (same as the ``impactgen`` script)."""

from __future__ import annotations

import sys

from impactgen.cli import main

sys.exit(main())
