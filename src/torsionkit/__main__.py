"""``python -m torsionkit``: the command line."""

import sys

from torsionkit.toolkit.cli import main

sys.exit(main())
