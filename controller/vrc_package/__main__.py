"""``python -m vrc``: the ``vrc`` command line."""

import sys

from vrc.controller.cli import main

sys.exit(main())
