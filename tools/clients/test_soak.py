"""A short soak (four minutes of vehicle time at --speed 20) in the test command; `tools/soak`
runs the hour the README reports."""

import json

import pytest

import soak
from conftest import binary


@pytest.mark.alone
def test_four_minutes_of_sorties_failures_churn_and_flood_leave_no_panic_and_every_failure_declared(tmp_path):
    out = tmp_path / "soak.json"
    code = soak.main(["--vehicle-s", "240", "--speed", "20", "--seed", "5", "--bin", binary(),
                      "--state-dir", str(tmp_path / "state"), "--json", str(out)])
    s = json.loads(out.read_text())
    assert code == 0, s["problems"]
    assert s["panics"] == 0 and s["crashes"] == 0 and s["bad_accepted"] == 0
    assert s["sorties"] >= 1 and s["failures_injected"] >= 1
    assert s["failures_detected"] == s["failures_injected"]
    assert s["flood_datagrams"] > 10_000
