"""The warm server: `vrc run` and `vrc check` start in milliseconds.

A heavy command line (numpy, Pinocchio, numba and its cached kernels, canopen, the PDL2 parser:
1.5–2 s before a run does anything) is made to start fast the way Bazel's, Gradle's or mypy's
daemons do it, and the way a real robot controller is already powered on when a program is
started on it: a server process that has imported and warmed all of that waits on a Unix
socket; the ``vrc`` console script hands its invocation over (argv, cwd, environment, umask and
its stdin/stdout/stderr file descriptors) and the server **forks** a child that runs the command
exactly as the fresh process would have, writing straight to the user's terminal, pipe or file.

Modules, one job each:

* :mod:`.stamp` — the compatibility stamp (what would make a forked child differ from a fresh
  process) and where the sockets live;
* :mod:`.protocol` — the frames on the socket;
* :mod:`.client` — the handover from the ``vrc`` process (stdlib only, a few ms);
* :mod:`.daemon` — the accept/fork/reap loop;
* :mod:`.child` — what a forked child does before and after ``cli.main``;
* :mod:`.warm` — what the server loads before it accepts;
* :mod:`.spawn` — starting a server detached (``VRC_SERVER=auto``);
* :mod:`.command` — ``vrc server status|start|stop``.
"""
