"""A sweep killed from outside takes its flights with it: ``lta turbulence --workers 2`` is
started for real, its two pool workers are seen flying, the sweep's process is killed with
SIGKILL (it can shut nothing down), and both workers are gone within a few seconds instead
of flying their queued flights to the end (``tools/experiments/turbulence._exit_with_parent``)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rig_files import REPO


def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``, from /proc."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _workers(pid: int) -> list[int]:
    """The sweep's pool workers: its children running multiprocessing's spawn main."""
    found = []
    for child in _children(pid):
        try:
            cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmd:
            found.append(child)
    return found


def test_killed_sweep_leaves_no_worker_flying(tmp_path):
    gains = REPO / "tools/design/results/compare/gains/lqi-split.parm"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "turbulence", "--out", str(tmp_path / "sweep"),
         "--winds", "8,10", "--seeds", "1", "--minutes", "3", "--scale", "1",
         "--workers", "2", "--params", str(gains)],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and len(workers) < 2:
            assert sweep.poll() is None, "the sweep ended before its workers were seen"
            time.sleep(0.5)
            workers = _workers(sweep.pid)
        assert len(workers) == 2, workers
        time.sleep(2.0)  # the workers are flying (their flights take minutes)
        assert all(_alive(w) for w in workers)
        os.kill(sweep.pid, signal.SIGKILL)
        sweep.wait(timeout=10)
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.25)
        assert not any(_alive(w) for w in workers), [w for w in workers if _alive(w)]
    finally:
        if sweep.poll() is None:
            sweep.kill()
        for w in workers:  # re-parented once the sweep is gone: killed by their own ids
            if _alive(w):
                os.kill(w, signal.SIGKILL)
