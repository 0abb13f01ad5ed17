"""A Ctrl-C ends in one line and exit status 130, whatever it interrupts (issue 30, item 5).

A real ``pom-study truth`` process gets SIGINT at moments tied to what it is doing: while
it parses its arguments and imports the verbs, while Dr.Jit and Mitsuba load (seen from
the process's memory map, where their libraries appear), and while it renders. Before the
fix, a Ctrl-C that tore Mitsuba's import ended in a SystemError, ImportError or NameError
traceback in about a third of the tries.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_scenes import SINE_16

ROOT = Path(__file__).resolve().parent.parent
INTERRUPTED = "pom-study: interrupted"


def _mapped(pid: int, name: str) -> bool:
    try:
        return name in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _interrupt(args: list[str], cwd: Path, after: str | None, delay: float
               ) -> tuple[int, str, bool]:
    """Start ``pom-study args``; once a library whose path holds ``after`` is mapped (None:
    at once), wait ``delay`` s and send SIGINT. Returns (status, stderr, whether the
    signal was sent while the process ran)."""
    proc = subprocess.Popen([sys.executable, "-m", "study.cli", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    deadline = time.monotonic() + 60
    while after and not _mapped(proc.pid, after) and proc.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.002)
    time.sleep(delay)
    sent = proc.poll() is None
    if sent:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err, sent


@pytest.mark.slow  # nine real processes, about 20 s
def test_ctrl_c_at_any_moment_of_startup_is_one_line_and_130(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(SINE_16)
    args = ["truth", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"),
            "--cache-dir", str(tmp_path / "cache")]
    # argument parsing and the verbs' imports; then Dr.Jit's and Mitsuba's extensions
    # loading (their import is where the tracebacks came from), then rendering
    moments = [(None, 0.25), ("drjit", 0.0), ("drjit", 0.01), ("drjit", 0.03),
               ("drjit", 0.06), ("drjit", 0.1), ("mitsuba", 0.0), ("mitsuba", 0.05),
               ("mitsuba", 0.2)]
    interrupted = 0
    for after, delay in moments:
        status, err, sent = _interrupt(args, tmp_path, after, delay)
        where = f"SIGINT {delay} s after {after or 'start'}: status {status}, stderr {err!r}"
        assert "Traceback" not in err and "Error" not in err, where
        if not sent or status == 0:  # it finished before the signal came
            assert status == 0, where
            continue
        assert status == 130, where
        assert err.rstrip("\n").splitlines()[-1].startswith(INTERRUPTED), where
        interrupted += 1
    assert interrupted >= len(moments) - 2  # nearly every moment caught it running
