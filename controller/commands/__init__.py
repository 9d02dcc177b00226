"""One module per `vrc` sub-command (see :mod:`vrc.controller.cli`)."""
