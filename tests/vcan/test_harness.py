"""Host-side checks of the vcan harness (fast; no QEMU boot, part of ``make test``).

The guest itself is exercised by ``make test-vcan`` (suite + missing-vcan check); here the
failure paths are driven with bogus inputs and stand-in processes, and the initramfs is read
back with an independent tool (GNU or busybox ``cpio``).
"""

from __future__ import annotations

import gzip
import importlib.util
import lzma
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"vcan_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


harness = _load("harness")
initramfs = harness.initramfs


@pytest.fixture
def sentinel_qemu(tmp_path: Path) -> tuple[Path, Path]:
    """A stand-in 'QEMU' that only records that it was started: (script, marker file)."""
    marker = tmp_path / "qemu-was-started"
    script = tmp_path / "fake-qemu"
    script.write_text(f"#!/bin/sh\ntouch {marker}\n")
    script.chmod(0o755)
    return script, marker


def test_bogus_kernel_fails_clearly_without_booting(tmp_path, sentinel_qemu, capsys):
    # Every other prerequisite is given (a stand-in busybox too), so the verdict is about the
    # kernel whatever this host has installed.
    qemu, marker = sentinel_qemu
    bogus = tmp_path / "no-such-vmlinuz"
    code = harness.main(
        ["--mode", "guest", "--kernel", str(bogus), "--qemu", str(qemu),
         "--busybox", str(qemu), "--results", str(tmp_path / "r"), "--quiet"]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == harness.Outcome.PREREQUISITE
    assert f"kernel image {bogus} does not exist" in out and "linux-image-amd64" in out
    assert not marker.exists()


def test_missing_qemu_names_the_package(tmp_path, capsys):
    code = harness.main(
        ["--mode", "guest", "--qemu", str(tmp_path / "no-qemu"), "--results", str(tmp_path)]
    )
    assert code == harness.Outcome.PREREQUISITE
    assert "qemu-system-x86" in capsys.readouterr().out


def test_missing_vcan_check_cannot_pass_when_the_guest_never_ran(tmp_path, sentinel_qemu):
    # The failure-path check must itself fail when the run failed for another reason.
    qemu, _ = sentinel_qemu
    code = harness.main(
        ["--expect-missing-vcan", "--kernel", str(tmp_path / "none"), "--qemu", str(qemu),
         "--results", str(tmp_path), "--quiet"]
    )  # fmt: skip
    assert code == harness.Outcome.TESTS_FAILED


def test_guest_that_ends_without_writing_a_status_is_a_failure(tmp_path, sentinel_qemu):
    if not any(Path("/boot").glob("vmlinuz-*")) or shutil.which("busybox") is None:
        pytest.skip("needs an installed kernel and busybox-static")
    qemu, marker = sentinel_qemu
    code = harness.main(
        ["--mode", "guest", "--qemu", str(qemu), "--results", str(tmp_path), "--quiet"]
    )
    if code == harness.Outcome.PREREQUISITE:
        pytest.skip("kernel/busybox prerequisites absent on this host")
    assert marker.exists()  # the stand-in ran and exited without results
    assert code == harness.Outcome.GUEST_FAILED
    summary = (tmp_path / "summary.json").read_text()
    assert "wrote no exit status" in summary


def test_time_out_kills_the_guest_process_group(tmp_path):
    # A stand-in that prints a line and then blocks until signalled (never ends on its own).
    cmd = [sys.executable, "-c", "import signal; print('booting', flush=True); signal.pause()"]
    run = harness.run_guest(cmd, timeout_s=0.5, console_log=tmp_path / "c.log", echo=False)
    assert run.timed_out and run.returncode is None
    assert (tmp_path / "c.log").read_text() == "booting\n"


@pytest.mark.parametrize(
    ("status", "junit", "setup", "expected"),
    [
        (0, (3, 0, 0, 0), None, "PASSED"),
        (0, (3, 0, 0, 3), None, "TESTS_FAILED"),  # everything skipped: vcan0 was not there
        (0, (0, 0, 0, 0), None, "TESTS_FAILED"),  # nothing collected
        (0, None, None, "TESTS_FAILED"),  # no report: cannot tell that anything ran
        (1, (3, 1, 0, 0), None, "TESTS_FAILED"),
        (None, None, None, "GUEST_FAILED"),  # no exit-status file
        (None, None, "cannot create vcan0", "GUEST_FAILED"),
    ],
)
def test_judge(status, junit, setup, expected):
    summary = None if junit is None else harness.JUnitSummary(*junit, time_s=1.0)
    outcome, message = harness.judge(status, summary, setup)
    assert outcome.name == expected
    if setup:
        assert setup in message


def test_read_junit_counts(tmp_path):
    xml = tmp_path / "j.xml"
    xml.write_text(
        '<testsuites><testsuite name="pytest" tests="4" failures="1" errors="0" skipped="2" '
        'time="2.5"></testsuite></testsuites>'
    )
    assert harness.read_junit(xml) == harness.JUnitSummary(4, 1, 0, 2, 2.5)
    assert harness.read_junit(tmp_path / "missing.xml") is None


def _fake_moddir(tmp_path: Path) -> Path:
    moddir = tmp_path / "modules"
    (moddir / "kernel").mkdir(parents=True)
    (moddir / "modules.dep").write_text(
        "kernel/a.ko:\n"
        "kernel/b-c.ko: kernel/a.ko\n"
        "kernel/d.ko: kernel/b-c.ko kernel/a.ko\n"
    )
    (moddir / "modules.builtin").write_text("kernel/builtin.ko\n")
    return moddir


def test_resolve_modules_orders_dependencies_first(tmp_path):
    moddir = _fake_moddir(tmp_path)
    order = initramfs.resolve_modules(moddir, ("d", "builtin", "a"))
    assert [m.name for m in order] == ["a", "b_c", "d"]
    with pytest.raises(initramfs.InitramfsError, match="'nope' not found"):
        initramfs.resolve_modules(moddir, ("nope",))


def test_resolve_modules_on_the_installed_kernel():
    try:
        kernel = harness.find_kernel()
    except harness.HarnessError:
        pytest.skip("no Debian kernel with vcan installed")
    names = [m.name for m in initramfs.resolve_modules(kernel.moddir, ("9p", "vcan", "can_raw"))]
    # Published load order (VCAN.md): 9pnet before 9p, can-dev before vcan, can before can-raw.
    assert names.index("9pnet") < names.index("9p")
    assert names.index("can_dev") < names.index("vcan")
    assert names.index("can") < names.index("can_raw")


def test_initramfs_reads_back_with_cpio(tmp_path):
    cpio = shutil.which("cpio")  # GNU cpio: an independent reader of the newc format
    busybox = Path(shutil.which("busybox") or "/nonexistent")
    if cpio is None or not busybox.is_file() or not initramfs.is_static_elf(busybox):
        pytest.skip("needs GNU cpio and busybox-static")
    module = initramfs.Module("x", tmp_path / "x.ko.xz")
    module.path.write_bytes(lzma.compress(b"\x7fELF-module-bytes"))
    image = initramfs.build_initramfs(busybox, [module], "#!/bin/busybox sh\n", "A=1\n")
    archive = gzip.decompress(image)

    def cpio_out(*args: str) -> bytes:
        return subprocess.run(
            [cpio, "--quiet", *args], input=archive, capture_output=True, check=True
        ).stdout

    listing = cpio_out("-t").decode().split()
    assert {"init", "vrc.conf", "bin/busybox", "dev/console", "lib/modules/x.ko"} <= set(listing)
    assert cpio_out("-i", "--to-stdout", "lib/modules/x.ko") == b"\x7fELF-module-bytes"
    assert cpio_out("-i", "--to-stdout", "bin/busybox") == busybox.read_bytes()
    verbose = cpio_out("-tv").decode().splitlines()
    console = next(line for line in verbose if line.endswith("dev/console"))
    assert console.startswith("crw") and "5," in console  # char device 5,1
    init = next(line for line in verbose if line.endswith(" init"))
    assert init.startswith("-rwxr-xr-x")


def test_static_elf_detection():
    busybox = shutil.which("busybox")
    if busybox is None:
        pytest.skip("busybox absent")
    assert initramfs.is_static_elf(Path(busybox)) is True  # Debian's busybox-static
    assert initramfs.is_static_elf(Path(sys.executable).resolve()) is False  # needs ld.so
    assert initramfs.is_static_elf(HERE / "guest_init.sh") is False


def test_guest_init_is_valid_shell():
    sh = shutil.which("sh")
    res = subprocess.run([sh, "-n", str(HERE / "guest_init.sh")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_scratch_dir_avoids_the_clone_and_its_python():
    assert harness.scratch_dir([Path("/work/x"), Path("/usr/bin/python3")]) == "/tmp"
    # A CI clone under /tmp must stay visible in the guest: scratch moves elsewhere.
    moved = harness.scratch_dir([Path("/tmp/ci/clone"), Path("/usr/bin/python3")])
    assert moved != "/tmp" and not Path("/tmp/ci/clone").is_relative_to(moved)
