"""Connecting to PyBullet leaves stdout to the caller (`vpg evaluate --json` prints one JSON
object there): PyBullet's own ``argv[0]=`` line goes to stderr."""
import subprocess
import sys


def test_connecting_prints_nothing_on_stdout():
    code = ("from vpg_sim_bridge.bullet_connect import direct_client\n"
            "client = direct_client()\n"
            "print('after')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout == "after\n"
    assert "argv[0]" in done.stderr  # still visible, on stderr
