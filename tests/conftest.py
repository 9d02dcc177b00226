"""Suite-wide set-up: every `vrc` process the tests start compiles the kernels it needs before
it runs (``VRC_KERNELS=compiled``), so that no result depends on what numba has cached
(controller/kernel_tier.py; its own tests set the mode they test)."""

from __future__ import annotations

import os

os.environ.setdefault("VRC_KERNELS", "compiled")
os.environ["VRC_SERVER"] = "off"  # no warm server (controller/server/) unless a test starts one
