"""``python -m slipplan`` runs the command line."""

import sys

from slipplan.cli import main

sys.exit(main())
