"""``python -m egrasp_drake.apps.cli``: the ``egrasp`` command line."""

import sys

from egrasp_drake.apps.cli import main

sys.exit(main())
