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


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_ctrl_c_in_a_sweep_reaches_its_helper_processes_and_is_still_one_line(
        tmp_path: Path) -> None:
    # A terminal's Ctrl-C goes to the whole process group: to the sweep, to the FLIP worker
    # processes it started (study/core/flip_worker.py) and to the process that makes the
    # next settings' truths (sweep.TruthsAhead). The sweep answers it with its one line; a
    # helper must stay quiet (no traceback of its own) and end with the sweep.
    from tiny_scenes import tiny_bricks, tiny_preset

    preset = tiny_preset(tmp_path / "p.toml", [tiny_bricks(tmp_path / "b.toml", image=True)],
                         ("all",), (1, 2, 4, 8, 16, 32, 64),
                         "[view_grid]\nelevations = [70, 50, 35, 20]\nwidth = 40\nheight = 40\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "study.cli", "run", "--preset", str(preset), "--no-report",
         "--cache-dir", str(tmp_path / "cache"), "--results", str(tmp_path / "results")],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)), start_new_session=True)
    deadline = time.monotonic() + 90
    # two FLIP workers, then (from the third setting on) the truths' process
    while len(_children(proc.pid)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    workers = _children(proc.pid)
    assert len(workers) >= 3 and proc.poll() is None, f"helper processes: {workers}"
    time.sleep(0.3)  # rows being scored
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.rstrip("\n").splitlines()[-1].startswith(INTERRUPTED), err
    # the helpers end too: a FLIP worker when its requests close, the truths' process once
    # the truth it was making is stored (a few seconds at most)
    def running(pid: int) -> bool:
        try:
            return "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()
        except OSError:
            return False

    deadline = time.monotonic() + 30
    while any(map(running, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(running, workers)), [p for p in workers if running(p)]
