"""A dapper command in a fresh interpreter, and which of the training stack's modules it loaded: commands that
read logs alone (reports) must work where torch and MuJoCo are not installed."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("torch", "mujoco", "trainer.loop.experiment")


def run_light(argv: list[str]) -> tuple[list[str], str]:
    """The command's output lines and the sorted list of ``HEAVY`` modules it imported (printed, so "[]" for
    none); fails the test with the command's output if it exits non-zero."""
    program = (
        "import sys\n"
        "from server.cli import main\n"
        f"code = main({argv!r})\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
        "sys.exit(code)"
    )
    proc = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    *listing, loaded = proc.stdout.strip().splitlines()
    return listing, loaded
