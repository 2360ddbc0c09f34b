"""Fixtures: an `octoftc sitl` on free loopback ports, stopped with Ctrl-C (SIGINT) after the test."""

import os
import pathlib
import re
import signal
import socket
import subprocess
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")  # pymavlink picks its MAVLink 2 dialect at import

ROOT = pathlib.Path(__file__).resolve().parents[2]
SPEED = float(os.environ.get("OCTOFTC_TEST_SPEED", "4"))


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "alone: makes a datagram storm (or a soak at --speed 20 under one) and times the service "
        "under it; tools/client-tests runs these after the other lines, so that neither disturbs "
        "the other's timing")


def binary():
    b = os.environ.get("OCTOFTC_BIN", str(ROOT / "target" / "release" / "octoftc"))
    if not pathlib.Path(b).exists():
        pytest.fail(f"{b} not found: build with `cargo build --release` or set OCTOFTC_BIN")
    return b


def free_udp_port():
    """A port free now, for a listener this process binds at once (a port handed to a process
    that binds later can be taken meanwhile: give such a listener port 0 and read it back)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Sitl:
    def __init__(self, links, state_dir, speed=SPEED, extra=()):
        self.state_dir = pathlib.Path(state_dir)
        self.log = open(self.state_dir / "sitl.log", "w")
        cmd = [binary(), "sitl", "--speed", str(speed), "--state-dir", str(self.state_dir)]
        for link in links:
            cmd += ["--mavlink", link]
        cmd += list(extra)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self.log, text=True)
        self.banner = []
        for _ in range(12):
            line = self.proc.stdout.readline()
            if not line:
                break
            self.banner.append(line)
            if "Ctrl-C" in line:
                break
        assert any("MAVLink link" in l for l in self.banner), "".join(self.banner)
        # Each link's local address as bound, in the order given: a link on port 0 is reached
        # through it (no port picked free beforehand, which another test's socket could take).
        self.local = [m.group(1) for l in self.banner
                      if (m := re.search(r"MAVLink link \S+ \(local ([^)]+)\)", l))]

    def port(self, i=0):
        """The local port of link `i` (its bound one: a link on port 0 names the port it got)."""
        return int(self.local[i].rsplit(":", 1)[1])

    def stop(self):
        if getattr(self, "tail", None) is not None:
            return self.tail
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                out, _ = self.proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                out, _ = self.proc.communicate()
            self.tail = out
        else:
            self.tail = self.proc.stdout.read()
        self.log.close()
        return self.tail

    def logs(self, suffix):
        return sorted((self.state_dir / "logs").glob(f"*{suffix}"))


@pytest.fixture
def pymav(tmp_path):
    """A pymavlink connection that listens on a port of its own, and a SITL sending to it."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = m.port.getsockname()[1]
    sitl = Sitl([f"udpout:127.0.0.1:{port}"], tmp_path)
    hb = m.wait_heartbeat(timeout=10)
    assert hb is not None, "no heartbeat from the SITL"
    m.target_system, m.target_component = 1, 1
    from mav import wait_ready

    wait_ready(m)
    yield m, sitl
    sitl.stop()
    m.close()
