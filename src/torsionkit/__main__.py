"""``python -m torsionkit``: the command line."""

import sys

from torsionkit.cli.main import main

sys.exit(main())
