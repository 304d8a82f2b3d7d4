"""``python -m quad_mj.cli COMMAND ...``: the same as ``quad-mj COMMAND ...``."""

import sys

from quad_mj.cli import main

sys.exit(main())
