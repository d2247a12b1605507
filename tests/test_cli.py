"""The command line as a user meets it: pipes, one-pose queries, JSON summary, units and words in the text."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EQCHECK = [sys.executable, "-P", "-m", "eqcheck"]


def test_closed_pipe_exits_quietly_with_141(tmp_path):
    # the reader is gone before the first line is written (the deterministic form of `| head -1`)
    for argv in (["torques"], ["torques", "--json"], ["run", "--no-log"]):
        with open(tmp_path / "err", "w+b") as err:
            p = subprocess.Popen(EQCHECK + argv, stdout=subprocess.PIPE, stderr=err, cwd=tmp_path)
            p.stdout.close()
            rc = p.wait(timeout=120)
            err.seek(0)
            text = err.read().decode()
        assert rc == 141, (argv, rc, text)
        assert "Traceback" not in text and "BrokenPipe" not in text and "Exception ignored" not in text, text
    assert sorted(q.name for q in tmp_path.iterdir()) == ["err"]  # nothing written in the cwd


def test_head_one_through_a_shell_is_quiet(tmp_path):
    cmd = f"set -o pipefail; {' '.join(EQCHECK)} torques | head -1; echo rc=${{PIPESTATUS[0]}}"
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    first, rc = res.stdout.splitlines()
    assert "seed_report.toml" in first and rc in ("rc=0", "rc=141")  # 0 when all output fit the pipe first
    assert res.stderr == "", res.stderr
