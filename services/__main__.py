"""`python -m services` runs the `radswarm` command line."""

import sys

from services.cli import main

sys.exit(main())
