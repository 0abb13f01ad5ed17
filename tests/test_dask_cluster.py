"""`pom-study run --scheduler` on a real Dask cluster: a scheduler and a worker started as
their own processes (`dask scheduler`, `dask worker`), the worker in another folder, as on
another machine with a shared file system. The run gives relative --cache-dir and --results
paths: the worker must write where the client means, not under its own folder."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from study.cli import main as cli_main

DASK = Path(sys.executable).with_name("dask")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.skipif(not DASK.is_file(), reason="no dask command beside this interpreter")
def test_a_worker_in_another_folder_writes_where_the_client_means(tmp_path, monkeypatch):
    here, there = tmp_path / "client", tmp_path / "worker"
    here.mkdir()
    there.mkdir()
    (here / "s.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "sine"
        resolution = 16
        [exercises]
        shadows = false
        [[views]]
        name = "a"
        elevation = 40
        width = 32
        height = 32
        """))
    (here / "p.toml").write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{here / 's.toml'}"]
        methods = ["pom"]
        steps = [4]
        adaptive = false
        truth_spp = 2
        """))
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], cwd=there, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(2)
        procs.append(subprocess.Popen(
            [str(DASK), "worker", f"tcp://127.0.0.1:{port}", "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard", "--local-directory", str(there / "dask")],
            cwd=there, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        monkeypatch.chdir(here)
        deadline = time.monotonic() + 60
        while True:  # the worker takes a few seconds to join
            from distributed import Client

            with Client(f"tcp://127.0.0.1:{port}", timeout=10) as c:
                if c.scheduler_info()["workers"]:
                    break
            assert time.monotonic() < deadline, "the dask worker did not join"
            time.sleep(1)
        assert cli_main(["run", "--preset", "p.toml", "--scheduler", f"tcp://127.0.0.1:{port}",
                         "--cache-dir", "cache", "--results", "results", "--no-report",
                         "--images"]) == 0
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)
    df = pd.read_csv(here / "results" / "p" / "results.csv")
    assert len(df) == 1 and df["uv_err_p95"].notna().all()
    # the worker's products (its strips: --images) went to the client's folders, none
    # under the worker's own
    assert list((here / "results" / "p" / "images").rglob("*.png"))
    assert any((here / "cache").rglob("*.json"))
    assert not (there / "results").exists() and not (there / "cache").exists()
