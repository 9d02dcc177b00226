"""The tiered start of the compiled kernels (controller/kernel_tier.py): numba's cache read
without compiling, the choice of path, one background compiler at a time, and a `vrc run` on an
empty cache that runs on the Python path and leaves the compiling to a background process."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from vrc.controller import kernel_tier
from vrc.controller.errors import UsageError

REPO = Path(__file__).resolve().parents[2]


def _python(code: str, env: dict, cwd: Path) -> str:
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_bad_mode_names_the_variable_and_the_value(monkeypatch):
    monkeypatch.setenv("VRC_KERNELS", "fastest")
    with pytest.raises(UsageError, match=r"VRC_KERNELS='fastest'.*auto, compiled, python"):
        kernel_tier.mode_from_env()
    monkeypatch.setenv("VRC_KERNELS", "")
    assert kernel_tier.mode_from_env() is kernel_tier.KernelMode.AUTO


def test_cached_is_what_numba_would_load(tmp_path):
    """A function is cached after a process compiled it, and not after its source changed
    (numba's stamp) or in another cache folder."""
    module = tmp_path / "tiny_kernel.py"
    module.write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n"
                      "    return x + 1.0\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    probe = """
        from vrc.controller.kernel_tier import is_cached
        import tiny_kernel
        print(is_cached(tiny_kernel.f))
        """
    assert _python(probe, env, tmp_path) == "False"
    _python("import tiny_kernel; tiny_kernel.f(1.0)", env, tmp_path)
    assert _python(probe, env, tmp_path) == "True"
    other = {**env, "NUMBA_CACHE_DIR": str(tmp_path / "other")}
    assert _python(probe, other, tmp_path) == "False"
    module.write_text(module.read_text() + "\n# edited: a new stamp\n")
    assert _python(probe, env, tmp_path) == "False"


class _FakeChild:
    pid = os.getpid()  # alive for as long as the test runs


def test_one_background_compiler_per_law(tmp_path, monkeypatch):
    # the pid of a process that has ended (for a lock left behind)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    started = []

    def fake_popen(argv, **kwargs):
        started.append((argv, kwargs["env"]["VRC_KERNELS"], kwargs["start_new_session"]))
        return _FakeChild()

    monkeypatch.setattr(kernel_tier.subprocess, "Popen", fake_popen)
    assert kernel_tier.start_background_compile("decentralized", tmp_path) == os.getpid()
    lock = kernel_tier.lock_path(tmp_path, "decentralized")
    assert lock.read_text().split()[0] == str(os.getpid())
    assert kernel_tier.start_background_compile("decentralized", tmp_path) is None
    assert len(started) == 1
    argv, mode, detached = started[0]
    assert argv[1:4] == ["-m", "vrc.controller.kernel_tier", "decentralized"]
    assert mode == "compiled" and detached
    # a lock left by a process that is gone is taken over
    lock.write_text(f"{dead}\n")
    assert kernel_tier.start_background_compile("decentralized", tmp_path) == os.getpid()
    assert len(started) == 2


def test_compile_first_follows_the_mode(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(kernel_tier, "is_cached", lambda k: False)
    monkeypatch.setattr(kernel_tier, "cache_dir", lambda k: tmp_path)
    monkeypatch.setattr(kernel_tier, "start_background_compile",
                        lambda law, folder: calls.append((law, folder)))
    monkeypatch.setenv("VRC_KERNELS", "compiled")
    assert kernel_tier.compile_first("decentralized")
    monkeypatch.setenv("VRC_KERNELS", "python")
    assert not kernel_tier.compile_first("decentralized")
    monkeypatch.setenv("VRC_KERNELS", "auto")
    assert kernel_tier.compile_first("decentralized", realtime=True)
    assert calls == []
    assert not kernel_tier.compile_first("computed-torque")
    assert calls == [("computed-torque", tmp_path)]
    monkeypatch.setattr(kernel_tier, "is_cached", lambda k: True)
    assert kernel_tier.compile_first("computed-torque")
    assert len(calls) == 1


def test_a_run_on_an_empty_cache_runs_in_python_and_compiles_in_the_background(tmp_path):
    program = tmp_path / "short.pdl"
    program.write_text(textwrap.dedent("""\
        PROGRAM short
        BEGIN
          MOVE TO {10, 0, -80, 0, 20, 0}
        END short
        """))
    cache = tmp_path / "cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "VRC_KERNELS": "auto"}
    done = subprocess.run([str(Path(sys.executable).with_name("vrc")), "run", str(program)],
                          env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    locks = list(cache.rglob("vrc-compiling-*.lock"))
    pids = [int(p.read_text().split()[0]) for p in locks if p.read_text().strip()]
    for pid in pids:  # the compiler is not this test's business: stop it
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pid, signal.SIGTERM)
    assert done.returncode == 0, done.stderr
    assert "Python" in done.stderr and "background" in done.stderr
    assert "ENDED" in done.stdout
    assert [p.name for p in locks] == ["vrc-compiling-decentralized.lock"]


def test_a_run_told_to_stay_in_python_says_nothing_of_a_compiler(tmp_path):
    """VRC_KERNELS=python on an empty cache: the Python path, no background compiler, and no
    message that one compiles (it used to say so)."""
    program = tmp_path / "short.pdl"
    program.write_text("PROGRAM short\nBEGIN\n  DELAY 20\nEND short\n")
    cache = tmp_path / "cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "VRC_KERNELS": "python"}
    done = subprocess.run([str(Path(sys.executable).with_name("vrc")), "run", str(program)],
                          env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "ENDED" in done.stdout
    assert "background" not in done.stderr and "compile" not in done.stderr
    assert not list(cache.rglob("vrc-compiling-*.lock"))
