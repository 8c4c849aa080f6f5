"""``python -m crane_bringup.cli``: what ``./crane`` runs."""

import sys

from crane_bringup.cli import main

sys.exit(main())
