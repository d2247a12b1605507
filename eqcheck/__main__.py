"""``python -m eqcheck``: the command line (`eqcheck.cli.main.main`)."""

import sys

from eqcheck.cli.main import main

sys.exit(main())
