"""A grid on a real two-node Ray cluster on this machine: ``ray start --head`` and ``ray start --address``
in processes of their own, each with its own temporary directory; the data folder disappears once the
driver has read it; one trial's worker is killed mid-trial and the trial is retried; every process
started is stopped by its id at the end."""

from __future__ import annotations

import os
import signal
import socket
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from ssrl_core.tables import grid, run_grid
from tests.learner.synthetic import move_folder_once_read, write_task_folder

RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _node_ports() -> list[str]:
    """Ports two nodes on one machine would otherwise share."""
    flags = ("--dashboard-agent-listen-port", "--dashboard-agent-grpc-port", "--metrics-export-port",
             "--runtime-env-agent-port", "--node-manager-port", "--object-manager-port")
    return [x for flag in flags for x in (flag, str(_free_port()))]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.Popen([RAY, "start", "--node-ip-address=127.0.0.1", "--num-cpus=1", "--object-store-memory=200000000",
                             "--disable-usage-stats", "--block", *args, *_node_ports()], env=env,
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    """The node's whole process group, by the id of the ``ray start`` process that leads it."""
    for sig, wait in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 10.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _wait_for(what: str, condition, timeout: float, nodes: list[subprocess.Popen], logs: list[Path]) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        for proc, log in zip(nodes, logs):
            if proc.poll() is not None:
                raise AssertionError(f"a ray start process exited ({proc.returncode}): {log.read_text()[-1500:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.5)


def _trial_workers() -> list[int]:
    """Ids of the Ray worker processes running a trial now (Ray names them after the task)."""
    out = subprocess.run(["ps", "-eo", "pid=,args="], capture_output=True, text=True).stdout
    return [int(line.split(None, 1)[0]) for line in out.splitlines() if "ray::run_trial" in line]


@pytest.mark.slow
def test_grid_on_two_nodes_with_a_killed_worker_and_no_shared_folder(tmp_path, monkeypatch):
    import ray

    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=2, length=30)
    trials = [t for t in grid("methods", str(bags), "smoke", [0], steps=300, eval_interval=300)
              if t.label in ("Finetune", "EWC", "SS-RL")]
    keys = {t.key for t in trials}  # hashed while the folder is there
    port = _free_port()
    short = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # Ray's socket paths must stay under 108 bytes
    temp = {"head": short / "head", "node2": short / "node2"}
    logs = [tmp_path / "head.log", tmp_path / "node2.log"]
    # Ray 2.61 starts a cluster only with an authentication token (~/.ray/auth_token, shared by every node and the
    # driver); --generate writes one where there is none, as a user setting up a cluster does first
    subprocess.run([RAY, "get-auth-token", "--generate"], capture_output=True, check=True, timeout=60)
    head = _start(["--head", f"--port={port}", f"--temp-dir={temp['head']}", "--include-dashboard=false",
                   f"--ray-client-server-port={_free_port()}"], logs[0])
    nodes = [head]
    killed: list[int] = []
    stop_killer = threading.Event()
    try:
        _wait_for("the head node", lambda: subprocess.run([RAY, "status", f"--address=127.0.0.1:{port}"],
                                                          capture_output=True).returncode == 0, 120.0, nodes, logs)
        nodes.append(_start([f"--address=127.0.0.1:{port}", f"--temp-dir={temp['node2']}"], logs[1]))
        ray.init(address=f"127.0.0.1:{port}", logging_level="WARNING", log_to_driver=False)
        _wait_for("the second node", lambda: sum(n["Alive"] for n in ray.nodes()) == 2, 120.0, nodes, logs)
        assert ray.cluster_resources()["CPU"] == 2
        ray.shutdown()  # run_grid connects by the address, as ssrl table --address does

        move_folder_once_read(monkeypatch)  # any later open of the path fails

        def kill_one_trial() -> None:
            while not stop_killer.is_set() and not killed:
                running = _trial_workers()
                if running:
                    time.sleep(1.0)  # let it get into its first task
                    try:
                        os.kill(running[0], signal.SIGKILL)
                        killed.append(running[0])
                    except ProcessLookupError:
                        continue
                time.sleep(0.2)

        killer = threading.Thread(target=kill_one_trial, daemon=True)
        killer.start()
        results = run_grid(trials, str(tmp_path / "cache"), address=f"127.0.0.1:{port}", results_dir=tmp_path / "trials")
        stop_killer.set()
        killer.join(5.0)
        assert killed, "no trial worker was seen to kill"
        assert not bags.exists()
        assert {f.stem for f in (tmp_path / "trials").glob("*.json")} == keys, "every trial finished, the killed one retried"
        assert all(len(r["matrix"]) == 2 and r["matrix"][1][0] is not None for r in results)
        assert len(list((tmp_path / "cache" / "teachers").glob("*.pt"))) == 2, "the teachers came home to the driver"
    finally:
        stop_killer.set()
        if ray.is_initialized():
            ray.shutdown()
        for proc in reversed(nodes):
            _stop(proc)
    leftover = subprocess.run(["ps", "-eo", "pid=,args="], capture_output=True, text=True).stdout
    shutil.rmtree(short, ignore_errors=True)
    assert str(short) not in leftover, f"a Ray process survived: {[l for l in leftover.splitlines() if str(short) in l]}"
