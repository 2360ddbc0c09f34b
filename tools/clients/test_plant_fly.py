"""End to end over the real device protocols: `octoftc plant` (the simulator behind a DroneCAN
ESC bus on a pseudo-terminal and IMU/motion capture as MAVLink) and `octoftc fly` (the stack on
its real backends); pymavlink flies the 2 m square, two top motors fail in the plant (the stack
is never told), and the vehicle lands and disarms."""

import os
import re
import subprocess
import sys
import time
import pathlib

from conftest import binary

HERE = pathlib.Path(__file__).parent


def start(cmd, log):
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT, text=True)


def wait_line(log, text, proc, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and text in log.read_text():
            return
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"no '{text}' in {log}:\n{log.read_text() if log.exists() else ''}")


def stop(p):
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def bound(log, pattern):
    """What a process printed of a port it was given (its links on port 0), by `pattern`."""
    m = re.search(pattern, log.read_text())
    assert m, f"no {pattern!r} in {log}:\n{log.read_text()}"
    return m.group(1)


def test_the_stack_on_its_real_backends_flies_the_square_through_two_plant_failures(tmp_path):
    # Every UDP port is bound by its listener on port 0 and read back from what it printed: a
    # port picked free and handed over later can be taken meanwhile by another test's socket,
    # which then reads the IMU instead of the stack (seen once in CI: never armable).
    esc = tmp_path / "esc"
    plant_log, fly_log = tmp_path / "plant.log", tmp_path / "fly.log"
    # Motors 6 and 2 (top motors, the paper's first two) fail 14 s and 24 s after liftoff: on the
    # square's first and second sides.
    plant = start([binary(), "plant", "--esc-pty", str(esc), "--seed", "3",
                   "--imu", "mavlink:udpin:127.0.0.1:0", "--position", "mavlink:udpin:127.0.0.1:0",
                   "--failures", "6@14,2@24", "--failures-from", "liftoff"], plant_log)
    fly = None
    try:
        wait_line(plant_log, "plant ready", plant, 20)
        imu = bound(plant_log, r"--imu (mavlink:udpout:127\.0\.0\.1:\d+)")
        pos = bound(plant_log, r"--position (mavlink:udpout:127\.0\.0\.1:\d+)")
        # The plant, the stack and the client share a 2-core machine that is not a real-time
        # host: a process descheduled for 50 ms (FS_IMU_LOSS_T's default, 25 samples of the
        # plant's 500 Hz IMU) is the CI machine's load, not an IMU failure, and it latches the
        # blind descent this test is not about. A flight computer keeps the default; here the
        # stack gets 0.25 s, through the same .params import a user would use.
        params = tmp_path / "ci-host.params"
        # And the paper's trajectory: pymavlink_square.py asks for its 0.3 m/s (DO_CHANGE_SPEED), here
        # its 0.2 m/s^2 (guided flight accelerates at MPC_ACC_HOR, 1 m/s^2 by default: with it, in this
        # test's realistic world on a loaded machine, the fused FDI followed motor 6's and 2's stops with
        # false motors 1 or 8 and 4, two runs of four on 2026-12-24; see the report of issue 19).
        params.write_text("# Vehicle-Id Component-Id Name Value Type\n1\t1\tFS_IMU_LOSS_T\t0.25\t9\n"
                          "1\t1\tMPC_ACC_HOR\t0.2\t9\n")
        fly = start([binary(), "fly", "--import-params", str(params), "--esc", f"dronecan:slcan:{esc}",
                     "--imu", imu, "--position", pos,
                     "--mavlink", "udpin:127.0.0.1:0", "--state-dir", str(tmp_path / "state")], fly_log)
        wait_line(fly_log, "MAVLink link", fly, 20)
        gcs = bound(fly_log, r"MAVLink link udpin:127\.0\.0\.1:0 \(local 127\.0\.0\.1:(\d+)\)")
        out = subprocess.run([sys.executable, str(HERE / "pymavlink_square.py"), "--url", f"udpout:127.0.0.1:{gcs}",
                              "--plant-failures", "6,2", "--timeout", "150"],
                             capture_output=True, text=True, timeout=200)
        logs = f"\n--- square\n{out.stdout[-3000:]}{out.stderr[-2000:]}\n--- fly\n{fly_log.read_text()[-3000:]}\n--- plant\n{plant_log.read_text()[-3000:]}"
        assert "imported 2 parameters" in fly_log.read_text(), logs
        # A network link and no signing key on a real vehicle: said loudly at start (issue 20.6).
        assert "warning: MAVLink is unsigned on a network link" in fly_log.read_text(), logs
        assert out.returncode == 0, logs
        assert "landed and disarmed after losing motors" in out.stdout, logs
        assert "6" in out.stdout and "2" in out.stdout
        assert "crash" not in plant_log.read_text().lower(), logs
    finally:
        if fly is not None:
            stop(fly)
        stop(plant)
    assert "loop timing" in fly_log.read_text()
    print([l for l in fly_log.read_text().splitlines() if l.startswith("loop timing:")])
