"""`gyro-sim demo`: node process + in-process demo publisher + MCAP + summary (short run)."""
from __future__ import annotations

import re

import pytest

from ros_node import demo

pytestmark = pytest.mark.ros


def test_profile_has_steps_and_sines_on_all_axes():
    import numpy as np

    t = np.linspace(0, 20, 2001)
    w = np.array([demo.profile(x) for x in t])
    assert w.shape == (2001, 3)
    for ax in range(3):
        assert len(np.unique(np.round(w[:, ax], 9))) > 10  # steps and a sine on every axis
    consts = [s for s in demo.segments(20.0) if s[2] == "const"]
    assert len(consts) >= 4 and any(s[2] == "sine" for s in demo.segments(20.0))


def test_demo_command_records_and_summarises(ros, tmp_path):
    out = tmp_path / "rec"
    r = ros.run_cli("demo", "--duration", "4", "--out-dir", out, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    files = list(out.glob("*.mcap"))
    assert len(files) == 1
    assert f"MCAP: {files[0]}" in r.stdout
    assert "noise std" in r.stdout and "commanded" in r.stdout
    rows = re.findall(r"\(([-+0-9., ]+)\)\s+\(([-+0-9., ]+)\)\s+max \|err\|", r.stdout)
    assert len(rows) >= 3, r.stdout
    from ros_node import recorder as R

    assert R.is_complete(files[0])
