"""``python -m e2r`` = the ``e2r`` command."""

import sys

from e2r.cli import main

sys.exit(main())
