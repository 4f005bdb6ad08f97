"""The drone units under a real systemd: a Debian container booted with systemd-nspawn.

What it shows (docs/design.md §7): deploy/install.sh installs the project (a venv in /opt/radswarm
from a wheelhouse, the units, rules, group and config) into a minimal Debian rootfs; booted,
the router, the CZT sensor service (on an emulator device directory), fusion and the agent
reach READY (`ActiveState=active` with their STATUS= text) in the default secure profile
(install.sh --pki puts a fleet PKI in /etc/radswarm/pki, keys root:radswarm 0640, which the
DynamicUser units read through SupplementaryGroups=radswarm); a SIGKILLed router gets a new
main process within 3 s (RestartSec=1); a SIGSTOPped router stops feeding its watchdog and
systemd kills and restarts it.

Cost: debootstrap once (~2 min, cached in $RADSWARM_ROOTFS_CACHE or the temp dir), the
dependency wheels once (cached beside it), then ~1.5 min to install and ~1-2 min to boot and
check. Skipped (with the reason) when not root, without debootstrap/systemd-nspawn, or when
the Debian mirror or the package index cannot be reached.

The container gets CAP_IPC_LOCK: nspawn's own seccomp filter refuses mlock() without it, and
zenoh mlock()s its shared-memory segment at session open (services then fail with "Unable to
create POSIX shm segment: OS error 1"). A real machine has no such filter.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SUITE = "bookworm"
MIRROR = "http://deb.debian.org/debian"
PACKAGES = "systemd,systemd-sysv,dbus,python3,python3-venv"
UNITS = ["radswarm-router", "radswarm-sensor@czt", "radswarm-fusion", "radswarm-agent"]
READY_TIMEOUT_S = 180.0
"""Python services start in 2-20 s here; the 2-core machine is shared with other work."""

pytestmark = [pytest.mark.container, pytest.mark.slow, pytest.mark.timeout(900)]

DRONE_TOML = """\
fleet = "ct"
uas = "u1"
[router]
listen = ["tls/127.0.0.1:7447"]
connect = []
[sensor.czt]
devices = "/var/lib/radswarm-emu/devices"
[fusion]
nav = "udpin:127.0.0.1:14550"
[agent]
autopilot = "udpout:127.0.0.1:14551"
"""


def _cache_dir() -> Path:
    path = Path(
        os.environ.get("RADSWARM_ROOTFS_CACHE") or Path(tempfile.gettempdir()) / "radswarm-rootfs"
    )
    path.mkdir(parents=True, exist_ok=True)
    return path


def _preconditions() -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root (debootstrap, systemd-nspawn)")
    for tool in ("debootstrap", "systemd-nspawn", "nsenter"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} missing (apt-get install debootstrap systemd-container)")


def _base_rootfs() -> Path:
    """A minimal Debian with systemd and python3, built once and kept in the cache."""
    base = _cache_dir() / f"{SUITE}-{platform.machine()}"
    if (base / ".radswarm-complete").exists():
        return base
    building = base.with_name(base.name + ".building")
    shutil.rmtree(building, ignore_errors=True)
    result = subprocess.run(
        ["debootstrap", "--variant=minbase", f"--include={PACKAGES}", SUITE, str(building),
         MIRROR],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    if result.returncode != 0:
        shutil.rmtree(building, ignore_errors=True)
        tail = (result.stdout + result.stderr).strip().splitlines()[-3:]
        pytest.skip(f"debootstrap could not build the rootfs from {MIRROR}: {' | '.join(tail)}")
    (building / ".radswarm-complete").touch()
    shutil.rmtree(base, ignore_errors=True)
    building.rename(base)
    return base


def _wheelhouse(tmp: Path) -> Path:
    """The project's wheel (built now) plus its dependencies' wheels (cached by pyproject)."""
    digest = hashlib.sha256((REPO / "pyproject.toml").read_bytes()).hexdigest()[:12]
    deps = _cache_dir() / f"wheels-{digest}"
    pip = [sys.executable, "-m", "pip", "wheel", "--quiet", "--disable-pip-version-check"]
    if not (deps / ".radswarm-complete").exists():
        shutil.rmtree(deps, ignore_errors=True)
        result = subprocess.run(
            [*pip, "--wheel-dir", str(deps), str(REPO)], capture_output=True, text=True,
            timeout=900,
        )  # fmt: skip
        if result.returncode != 0:
            pytest.skip(f"cannot fetch the dependency wheels: {result.stderr.strip()[-300:]}")
        for stale in deps.glob("radswarm-*.whl"):
            stale.unlink()  # the project's wheel is rebuilt every run, below
        (deps / ".radswarm-complete").touch()
    house = tmp / "wheels"
    result = subprocess.run(
        [*pip, "--no-deps", "--wheel-dir", str(house), str(REPO)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    for wheel in deps.glob("*.whl"):
        shutil.copy2(wheel, house / wheel.name)
    return house


def _nspawn(root: Path, *args: str) -> list[str]:
    """nspawn, unregistered, with only a loopback of its own (the fixed port 7447 stays inside)."""
    return [
        "systemd-nspawn", "--quiet", "--register=no", "--keep-unit", "--private-network",
        "-D", str(root), *args,
    ]  # fmt: skip


def _container_init(nspawn_pid: int, timeout_s: float = 30.0) -> int:
    """The container's PID 1 (systemd) as the host sees it: a descendant of nspawn."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frontier = [nspawn_pid]
        while frontier:
            pid = frontier.pop(0)
            with contextlib.suppress(OSError):
                if pid != nspawn_pid and Path(f"/proc/{pid}/comm").read_text().strip() == "systemd":
                    return pid
                for task in Path(f"/proc/{pid}/task").iterdir():
                    frontier += [int(c) for c in (task / "children").read_text().split()]
        time.sleep(0.2)
    raise TimeoutError("the container's systemd did not appear")


class Container:
    """A booted container, driven from the host by nsenter into its namespaces."""

    def __init__(self, init_pid: int) -> None:
        self.init_pid = init_pid

    def run(self, *argv: str, timeout_s: float = 30.0) -> str:
        result = subprocess.run(
            ["nsenter", "-t", str(self.init_pid), "-a", *argv],
            capture_output=True, text=True, timeout=timeout_s,
        )  # fmt: skip
        return result.stdout

    def show(self, unit: str) -> dict[str, str]:
        out = self.run(
            "systemctl", "show", "-p", "ActiveState,SubState,StatusText,MainPID,NRestarts,Result",
            f"{unit}.service",
        )  # fmt: skip
        return dict(line.split("=", 1) for line in out.splitlines() if "=" in line)

    def wait_active(self, unit: str, timeout_s: float = READY_TIMEOUT_S) -> dict[str, str]:
        deadline = time.monotonic() + timeout_s
        state: dict[str, str] = {}
        while time.monotonic() < deadline:
            state = self.show(unit)
            if state.get("ActiveState") == "active" and state.get("MainPID", "0") != "0":
                return state
            time.sleep(0.5)
        raise AssertionError(f"{unit} not active within {timeout_s} s: {state}\n{self.log(unit)}")

    def log(self, unit: str) -> str:
        return self.run("journalctl", "-b", "-u", f"{unit}.service", "--no-pager", "-n", "30")


def _drone_pki(tmp: Path) -> Path:
    """What the operator copies to drone u1: ca.pem and drone-u1 (the CA key stays here)."""
    import datetime as dt

    from shared import pki

    now = dt.datetime.now(dt.UTC)
    pki.init_ca(tmp / "ca", "ct", now=now)
    ident = pki.issue(tmp / "ca", "drone", "u1", now=now)
    host = tmp / "pki-u1"
    host.mkdir()
    for path in (ident.ca_path, ident.cert_path, ident.key_path):
        shutil.copy2(path, host / path.name)
    return host


@pytest.fixture(scope="module")
def container(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Container]:
    _preconditions()
    base = _base_rootfs()
    tmp = tmp_path_factory.mktemp("container")
    house = _wheelhouse(tmp)
    host_pki = _drone_pki(tmp)
    root = tmp / "root"
    subprocess.run(["cp", "-a", "--reflink=auto", str(base), str(root)], check=True)
    install = subprocess.run(
        _nspawn(root, f"--bind-ro={REPO}:/src", f"--bind-ro={house}:/wheels",
                f"--bind-ro={host_pki}:/pki", "/src/deploy/install.sh", "drone",
                "--wheelhouse", "/wheels", "--pki", "/pki", "--sensors", "czt"),
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert install.returncode == 0, install.stdout + install.stderr
    (root / "etc/radswarm/drone.toml").write_text(DRONE_TOML)
    devices = root / "var/lib/radswarm-emu/devices"
    devices.mkdir(parents=True)
    for path in (devices, devices.parent):
        path.chmod(0o755)
    log = (tmp / "boot.log").open("wb")
    boot = subprocess.Popen(
        _nspawn(root, "--capability=CAP_IPC_LOCK", "--console=read-only", "--boot"),
        stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    init_pid = 0
    try:
        init_pid = _container_init(boot.pid)
        box = Container(init_pid)
        box.run("systemctl", "is-system-running", "--wait", timeout_s=READY_TIMEOUT_S)
        yield box
    finally:
        if init_pid:
            with contextlib.suppress(subprocess.TimeoutExpired):
                Container(init_pid).run("systemctl", "poweroff", "--no-block", timeout_s=10)
        try:
            boot.wait(timeout=30)
        except subprocess.TimeoutExpired:  # a stuck shutdown: end the whole container
            with contextlib.suppress(ProcessLookupError):
                if init_pid:
                    os.kill(init_pid, signal.SIGKILL)
            boot.kill()
            boot.wait(timeout=30)
        log.close()
        shutil.rmtree(root, ignore_errors=True)


def test_units_reach_ready(container: Container) -> None:
    """READY=1 from each service (after its first healthy cycle) made the unit active."""
    router = container.wait_active("radswarm-router")
    assert router["StatusText"] == "router up on tls/127.0.0.1:7447", router
    # READY=1 comes with the first health that is ok or degraded (fusion has no nav fix and the
    # agent no autopilot here, which is degraded, not failed: shared/mesh/runtime.py)
    for unit, name in (("sensor@czt", "sensor-czt"), ("fusion", "fusion"), ("agent", "agent")):
        status = container.wait_active(f"radswarm-{unit}")["StatusText"]
        assert status in (f"{name} ok", f"{name} degraded"), status


def test_sigkill_restarts_within_3_s(container: Container) -> None:
    before = container.wait_active("radswarm-router")
    killed = time.monotonic()
    container.run("systemctl", "kill", "-s", "SIGKILL", "--kill-who=main", "radswarm-router")
    new_pid_s = None
    while time.monotonic() - killed < 10.0:
        pid = container.show("radswarm-router").get("MainPID", "0")
        if pid not in ("0", before["MainPID"]):
            new_pid_s = time.monotonic() - killed
            break
        time.sleep(0.05)
    assert new_pid_s is not None and new_pid_s <= 3.0, f"new main process after {new_pid_s} s"
    after = container.wait_active("radswarm-router")
    assert int(after["NRestarts"]) == int(before["NRestarts"]) + 1
    print(f"SIGKILL: new router process after {new_pid_s:.2f} s")


def test_watchdog_miss_restarts(container: Container) -> None:
    """A frozen router (SIGSTOP) feeds no watchdog: systemd aborts and restarts it."""
    before = container.wait_active("radswarm-router")
    stopped = time.monotonic()
    container.run("systemctl", "kill", "-s", "SIGSTOP", "--kill-who=main", "radswarm-router")
    deadline = stopped + 10.0 + 60.0  # WatchdogSec=10s, then the abort and a restart
    restarted = False
    while time.monotonic() < deadline:
        state = container.show("radswarm-router")
        if state.get("MainPID", "0") not in ("0", before["MainPID"]):
            restarted = True
            break
        time.sleep(0.5)
    elapsed_s = time.monotonic() - stopped
    journal = container.log("radswarm-router")
    assert restarted, journal
    assert "Watchdog timeout (limit 10s)" in journal, journal
    assert elapsed_s >= 9.0, f"restarted after {elapsed_s:.1f} s: before the watchdog could fire"
    container.wait_active("radswarm-router")
    print(f"watchdog: frozen router replaced after {elapsed_s:.1f} s")
