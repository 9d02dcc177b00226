# The two commands of the README: `make demo` and `make test`. Each creates .venv when it is
# missing and installs the project into it (re-installing only when pyproject.toml changes or a
# package file is added or removed).
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.vrc-installed
FILES  := $(VENV)/.vrc-files
PARTS  := controller drives interpreter planner

.PHONY: demo test test-bare test-vcan lint bench clean FORCE

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# An editable install in setuptools' strict mode: a tree of symlinks to the sources under
# build/ and a .pth naming it, instead of the default mode's import finder, which a .pth
# imports at every interpreter start (~10 ms of every `vrc` command). Edits are live through
# the links; a file added or removed needs a re-install, hence $(FILES).
$(STAMP): pyproject.toml $(FILES) | $(PY)
	$(PY) -m pip install --quiet -e '.[test]' --config-settings editable_mode=strict
	touch $(STAMP)

# The package folders' files (without caches and dot-files), rewritten only when the list
# changes: its date then says when a file was last added or removed.
$(FILES): FORCE | $(PY)
	@find $(PARTS) -name __pycache__ -prune -o -name '.*' -prune -o -type f \
	    ! -name '*.pyc' ! -name '*.nbi' ! -name '*.nbc' ! -name '*.lock' -print \
	    | LC_ALL=C sort > $@.new
	@if cmp -s $@.new $@; then rm -f $@.new; else mv -f $@.new $@; fi

demo: $(STAMP)
	$(VENV)/bin/vrc run programs/pack.pdl --cycles 3

test: $(STAMP)
	$(VENV)/bin/pytest -q -n 2 -m "not vcan"
	$(VENV)/bin/ruff check .

# The same suite as a bare machine runs it: the Debian programs and kernel of the extra suites
# hidden in a private mount namespace (.ci/bare-host; needs root).
test-bare: $(STAMP)
	.ci/bare-host $(MAKE) --no-print-directory test

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(VENV)/bin/vrc bench all

clean:
	rm -rf $(VENV) build *.egg-info

# The vcan suite on a real kernel CAN bus (tests/vcan/README.md): natively on a host with
# SocketCAN, otherwise inside a QEMU guest running Debian's kernel; then the failure-path check
# (a guest without vcan must make the harness fail, not hang and not pass).
test-vcan: $(STAMP)
	$(PY) tests/vcan/harness.py
	$(PY) tests/vcan/harness.py --expect-missing-vcan --quiet --timeout 180
