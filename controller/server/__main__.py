"""``python -m vrc.controller.server SOCKET STAMP``: run a warm server (see :mod:`.daemon`)."""

import sys

from vrc.controller.server.daemon import main

sys.exit(main())
