"""MAVSDK-Python 4.x (PyPI, pinned) flies the 2 m square at 1 m and loses the paper's four top
motors (6, 2, 4, 8) during the mission, through the copyable script tools/clients/mavsdk_square.py."""

import json
import pathlib
import subprocess
import sys

from conftest import Sitl

HERE = pathlib.Path(__file__).resolve().parent


def test_mavsdk_square_with_four_top_motor_failures(tmp_path):
    # The SITL listens on a port of its own; MAVSDK, as a ground station, sends to it.
    sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path)
    try:
        out = subprocess.run(
            [sys.executable, str(HERE / "mavsdk_square.py"), "--url", f"udpout://127.0.0.1:{sitl.port()}", "--timeout", "240"],
            capture_output=True, text=True, timeout=300,
        )
    finally:
        tail = sitl.stop()
    lines = [l for l in out.stdout.splitlines() if l.startswith("{")]
    assert lines, out.stdout[-3000:] + out.stderr[-3000:]
    summary = json.loads(lines[-1])
    assert summary["finished"], summary
    assert summary["landed"], summary
    assert summary["injected"] == [6, 2, 4, 8], summary
    assert summary["samples"] > 50
    assert summary["max_edge_distance_m"] < 0.5, summary
    texts = summary["texts"]
    for motor, left in [(6, 7), (2, 6), (4, 5), (8, 4)]:
        assert any(t.startswith(f"motor {motor} failed, reconfigured: STSMC, {left} motors left") for t in texts), texts
    assert out.returncode == 0, out.stdout[-2000:]
    print(f"max distance from the square's edges: {summary['max_edge_distance_m']:.3f} m; {tail.strip().splitlines()[-2] if tail else ''}")
