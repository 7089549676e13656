"""``python -m calib`` is the ``isocal`` command line."""

import sys

from calib.cli import main

sys.exit(main())
