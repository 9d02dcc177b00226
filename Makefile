# The two commands of the README: `make demo` and `make test`. Each creates .venv when it is
# missing and installs the project into it (re-installing only when pyproject.toml changes).
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.vrc-installed

.PHONY: demo test test-bare test-vcan lint bench clean

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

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
