"""``python -m fastslow`` runs the command line."""

import sys

from fastslow.cli import main

sys.exit(main())
