"""``python -m graphcal`` runs the command line."""

import sys

from graphcal.cli import main

sys.exit(main())
