"""The teardown deadline of a node process fires while a C call holds the GIL."""

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# A Python timer (what the node processes used before) and the deadline, then a C call that holds the
# GIL for minutes, as rclpy does while Fast DDS livelocks in the participant's deletion.
SCRIPT = """
import os, re, sys, threading
from gyro_sim.ros.exit_deadline import arm_exit_deadline
threading.Timer(0.3, os._exit, args=(9,)).start()
assert arm_exit_deadline(1.0, int(sys.argv[1]))
re.match(r"(a+)+$", "a" * 40 + "b")
"""


def test_the_deadline_ends_a_process_stuck_in_c_with_its_own_exit_code():
    """Exit code 0 and 3 come through; the Python timer (0.3 s, exit 9) never ran; stacks are on stderr."""
    for code in (0, 3):
        start = time.monotonic()
        proc = subprocess.run([sys.executable, "-c", SCRIPT, str(code)], cwd=ROOT, capture_output=True,
                              text=True, timeout=30)
        took = time.monotonic() - start
        assert proc.returncode == code, proc.stderr
        assert 1.0 <= took < 10.0, took
        assert "Timeout" in proc.stderr and 'line 6 in <module>' in proc.stderr, proc.stderr
