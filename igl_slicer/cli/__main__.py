"""``python -m igl_slicer.cli``."""

import sys

from . import main

sys.exit(main())
