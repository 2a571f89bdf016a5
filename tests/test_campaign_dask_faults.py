"""Dask faults and the one-line promise (issue 12, items 7, 14, 15, 16): a killed only worker,
an unreachable or malformed ``--scheduler``, a script without ``if __name__ == "__main__":``
and Ctrl-C to the process group.

Same light campaign as ``test_campaign_faults.py`` (2 sites x 5 cases, chunks of 2 cases); the
reference is an uninterrupted in-process run; comparisons are exact and NaN-equal.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
import xarray as xr
from test_campaign_faults import CHUNK, ENV, N_CHUNKS, _computed, _edlmc, _parts, _wait_for
from test_campaign_runner import N_CASES, _same

from edlmc.campaigns import load_cases, load_manifest, load_trajectories, run_campaign

#: slow: real dask clusters, killed workers and Ctrl-C to a process group
#: (`make test-fast` leaves them out)
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
CONNECT_TIMEOUT_S = 3.0
MARGIN_S = 30.0  # interpreter start and imports on a loaded machine


@pytest.fixture(scope="module")
def ref_dir(camp, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dask-faults-ref") / "ref"
    r = run_campaign(camp, out=out, workers=0, chunk_size=CHUNK, progress=False)
    assert r.status == "complete" and r.computed == N_CASES
    return out


def _same_run(out: Path, ref_dir: Path) -> None:
    m = load_manifest(out)
    assert m["status"] == "complete", m["status"]
    assert [c["status"] for c in m["chunks"]] == ["done"] * N_CHUNKS
    raw = pd.read_parquet(out / "cases")
    assert len(raw) == N_CASES and raw["case_id"].is_unique
    _same(load_cases(out), load_cases(ref_dir))
    xr.testing.assert_equal(load_trajectories(out), load_trajectories(ref_dir))


def _kill_session(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)


def _spawned_worker_pid(campaign_pid: int) -> int | None:
    """The dask worker process: the one multiprocessing child of the campaign process (a
    LocalCluster's nannies live in the campaign process itself)."""
    import psutil

    try:
        kids = psutil.Process(campaign_pid).children()
    except psutil.NoSuchProcess:
        return None

    def spawned(p: psutil.Process) -> bool:
        try:
            return "spawn_main" in " ".join(p.cmdline())
        except psutil.Error:
            return False

    workers = [p.pid for p in kids if spawned(p)]
    return workers[0] if len(workers) == 1 else None


# --------------------------------------------------------------------------------------
# item 7: the only worker is killed; its nanny restarts it and the campaign completes
# --------------------------------------------------------------------------------------

def test_killed_only_worker_restarts_and_campaign_completes(camp, ref_dir, tmp_path):
    out = tmp_path / "one-worker"
    proc = subprocess.Popen([*_edlmc(), "campaign", "run", str(camp), "--out", str(out),
                             "--workers", "1", "--chunk-size", str(CHUNK), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ENV, start_new_session=True)
    try:
        _wait_for(lambda: len(_parts(out)) >= 1, 180, "the first Parquet part", proc)
        assert len(_parts(out)) < N_CHUNKS, "run finished before its worker could be killed"
        victim = _spawned_worker_pid(proc.pid)
        assert victim is not None, "no single dask worker process found"
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        _kill_session(proc)
    assert proc.returncode == 0, stdout + stderr
    assert _computed(stdout) == N_CASES
    assert load_manifest(out)["result"]["last_run"]["errors"] == []
    _same_run(out, ref_dir)


# --------------------------------------------------------------------------------------
# item 14: --scheduler that is closed, silent or malformed: one line, exit 2, nothing made
# --------------------------------------------------------------------------------------

def _closed_port() -> str:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"tcp://127.0.0.1:{port}"


@pytest.fixture
def silent_peer() -> Iterator[str]:
    """A socket on 127.0.0.1 that accepts connections and never answers (for at most 120 s)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop = threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        deadline = time.monotonic() + 120
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    finally:
        stop.set()
        th.join(timeout=5)
        for c in held:
            c.close()
        srv.close()


@pytest.mark.parametrize("kind", ["closed-port", "silent-peer", "malformed-ipv6",
                                  "malformed-word"])
def test_bad_scheduler_is_one_line_and_writes_nothing(kind, camp, tmp_path, request):
    address = {"closed-port": _closed_port, "malformed-ipv6": lambda: "tcp://:::x",
               "malformed-word": lambda: "nonsense",
               "silent-peer": lambda: request.getfixturevalue("silent_peer")}[kind]()
    out = tmp_path / "never"
    t0 = time.monotonic()
    r = subprocess.run([*_edlmc(), "campaign", "run", str(camp), "--out", str(out),
                        "--scheduler", address, "--connect-timeout", str(CONNECT_TIMEOUT_S),
                        "--chunk-size", str(CHUNK), "--quiet"],
                       capture_output=True, text=True, env=ENV,
                       timeout=CONNECT_TIMEOUT_S + MARGIN_S + 30)
    elapsed = time.monotonic() - t0
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "--scheduler" in lines[0] or "scheduler" in lines[0], lines[0]
    assert "Traceback" not in r.stderr + r.stdout
    assert not out.exists(), sorted(p.name for p in out.iterdir())
    assert elapsed < CONNECT_TIMEOUT_S + MARGIN_S, elapsed


def test_bad_connect_timeout_is_refused(camp, tmp_path):
    with pytest.raises(ValueError, match="connect_timeout"):
        run_campaign(camp, out=tmp_path / "x", scheduler="tcp://127.0.0.1:1",
                     connect_timeout=0, progress=False)
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------------------
# item 15: a plain script without `if __name__ == "__main__":` and workers=2
# --------------------------------------------------------------------------------------

def test_unguarded_script_with_workers_runs_once(camp, ref_dir, tmp_path):
    out = tmp_path / "script-out"
    script = tmp_path / "plain_script.py"
    script.write_text(textwrap.dedent(f"""\
        import edlmc
        print("script body ran", flush=True)
        run = edlmc.run_campaign({str(camp)!r}, out={str(out)!r}, workers=2,
                                 chunk_size={CHUNK}, progress=False)
        print("status", run.status, run.computed, flush=True)
        """))
    env = {**ENV, "PYTHONPATH": os.pathsep.join(
        [*filter(None, [os.environ.get("PYTHONPATH")]), str(REPO)])}
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                       timeout=300, cwd=tmp_path)
    if r.returncode == 0:
        assert r.stdout.count("script body ran") == 1, r.stdout  # not re-run by the workers
        assert f"status complete {N_CASES}" in r.stdout, r.stdout + r.stderr
        assert "Traceback" not in r.stderr, r.stderr
        _same_run(out, ref_dir)
    else:  # the other allowed outcome: one clear line, nothing written
        lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
        assert len(lines) == 1, r.stderr
        assert not out.exists()


# --------------------------------------------------------------------------------------
# item 16: Ctrl-C to the whole process group with 2 local workers
# --------------------------------------------------------------------------------------

@contextlib.contextmanager
def _sigint_as_at_a_terminal() -> Iterator[None]:
    """SIGINT with its default action while a child is started. A test run launched in the
    background by a shell without job control (``make test &``) ignores SIGINT, a child
    inherits that, and a Python child then keeps it ignored: the Ctrl-C a terminal user
    sends would never reach the run under test."""
    old = signal.getsignal(signal.SIGINT)
    if old is not signal.SIG_IGN:
        yield
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def test_ctrl_c_to_process_group_is_quiet_and_resumable(camp, ref_dir, tmp_path):
    out = tmp_path / "ctrl-c"
    cmd = [*_edlmc(), "campaign", "run", str(camp), "--out", str(out), "--workers", "2",
           "--chunk-size", str(CHUNK)]
    with _sigint_as_at_a_terminal():
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=ENV, start_new_session=True)
    try:
        _wait_for(lambda: len(_parts(out)) >= 1, 180, "the first Parquet part", proc)
        assert len(_parts(out)) < N_CHUNKS, "run finished before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        _kill_session(proc)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr, stderr
    spam = [ln for ln in stderr.splitlines() if not ln.startswith("[edlmc]")]
    assert not spam, stderr
    assert "interrupted" in stderr
    assert load_manifest(out)["status"] == "interrupted"

    r = subprocess.run([*cmd[:-4], "--workers", "0", "--chunk-size", str(CHUNK), "--resume",
                        "--quiet"], capture_output=True, text=True, env=ENV, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    _computed(r.stdout)
    _same_run(out, ref_dir)
