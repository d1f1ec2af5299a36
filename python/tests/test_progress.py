"""The progress bar: drawn on stderr when it is a terminal and progress=True,
never otherwise (run in a child process whose stderr is a pty or a pipe)."""

import os
import pty
import subprocess
import sys

import pytest

from conftest import copy_blocker

# R = 48: a few seconds of precomputation, long enough for the bar to draw.
SCRIPT = """
import sys, polylight
polylight.Scene.load(sys.argv[1]).precompute(resolution=48, progress=sys.argv[2] == "1")
print("done", flush=True)
"""


def run_with_stderr_on_a_pty(scene, progress):
    leader, follower = pty.openpty()
    p = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(scene), "1" if progress else "0"],
        stdout=subprocess.PIPE,
        stderr=follower,
    )
    os.close(follower)
    out = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # EIO: the child closed the pty
            break
        if not chunk:
            break
        out += chunk
    os.close(leader)
    stdout, _ = p.communicate(timeout=120)
    assert p.returncode == 0 and b"done" in stdout
    return out.decode(errors="replace")


@pytest.mark.parametrize("progress", [True, False])
def test_bar_only_on_a_terminal_when_asked(tmp_path, progress):
    terminal = run_with_stderr_on_a_pty(copy_blocker(tmp_path / "t"), progress)
    if progress:
        assert "vertices" in terminal and "/298" in terminal
    else:
        assert terminal == ""


def test_no_bar_on_a_pipe(tmp_path):
    scene = copy_blocker(tmp_path / "p")
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(scene), "1"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout == "done\n" and p.stderr == ""
