"""The configs the vcan tests write are valid, as the VM builds them (SLOW = 4) and as a lab host does.

The vcan suite runs only in the vcan stage; a config bound that its relaxed timings cross (the
120 s boot timeout in the VM against a 60 s cap did) would otherwise surface only there, minutes in.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# The timing overrides tests/vcan/test_vcan_e2e.py writes, test by test.
CHECK = """
import sys, tempfile
from pathlib import Path
sys.path[:0] = [sys.argv[1] + "/tests/vcan", sys.argv[1]]
from vcan_support import SLOW, relaxed_timing, write_config
from acrobot_hil.config import load_config

cases = [relaxed_timing(), relaxed_timing(heartbeat_ms=5000, sync_loss_s=60.0),
         relaxed_timing(heartbeat_ms=60_000, sync_loss_s=60.0, rpdo_cycles=4)]
cases[1]["emulator"]["abort_connection_option"] = 1
cases[2]["emulator"]["abort_connection_option"] = 2
with tempfile.TemporaryDirectory() as tmp:
    for i, overrides in enumerate(cases):
        load_config(write_config(Path(tmp) / f"vcan{i}.yaml", overrides))
print(f"SLOW={SLOW:g}: {len(cases)} configs valid")
"""


@pytest.mark.parametrize("in_vm", [True, False])
def test_the_vcan_suites_configs_validate(in_vm: bool) -> None:
    env = {k: v for k, v in os.environ.items() if k != "ACROBOT_VCAN_IN_VM"}
    if in_vm:
        env["ACROBOT_VCAN_IN_VM"] = "1"
    out = subprocess.run(
        [sys.executable, "-c", CHECK, str(REPO)], env=env, capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout == f"SLOW={4 if in_vm else 1}: 3 configs valid\n"
