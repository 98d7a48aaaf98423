"""``python -m twomass_ctrl`` runs the ``twomass-ctrl`` command."""

import sys

from .cli import main

sys.exit(main())
