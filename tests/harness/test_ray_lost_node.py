"""``--backend ray`` on a local Ray cluster: a node lost mid-run neither hangs the run nor loses or doubles an episode.

A head node without CPUs (no actor can be placed there) and worker nodes of one CPU
each (``ray.cluster_utils.Cluster``); a thread removes a worker node once ``K``
records are in ``episodes.jsonl``, while that node's actor holds episodes.
"""

import os
import re
import signal
import sys
import textwrap
import threading
import time

import pytest

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

from dsd_bench.harness import ray_backend  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402

EPISODES, K = 6, 2
DEADLINE_S = 120
STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)
SPEC = "ray_slow_helper:make"
HELPER = textwrap.dedent("""
    import time

    from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy


    class Slow(LightTrackScriptedPolicy):
        '''The scripted policy, 0.4 s slower per episode (so that a node can be removed while it plays one).'''

        def reset(self, task):
            time.sleep(0.4)
            super().reset(task)


    def make(suite, codec):
        return Slow()
""")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A head node with no CPU; the driver (this process) connected to it; shut down however the tests end."""
    root = tmp_path_factory.mktemp("ray_cluster")
    (root / "ray_slow_helper.py").write_text(HELPER)
    sys.path.insert(0, str(root))
    if ray.is_initialized():
        ray.shutdown()
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    try:
        env = {"PYTHONPATH": str(root), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        ray.init(address=c.address, log_to_driver=False, runtime_env={"env_vars": env})
        yield c
    finally:
        ray.shutdown()
        c.shutdown()
        sys.path.remove(str(root))


@pytest.fixture
def add_node(cluster):
    """``add_node()``: a worker node of one CPU, removed at the end of the test if it is still there."""
    added = []

    def add():
        node = cluster.add_node(num_cpus=1)
        added.append(node)
        cluster.wait_for_nodes()
        return node

    yield add
    for node in added:
        if node in cluster.worker_nodes:
            cluster.remove_node(node)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same episodes played in this process (the ``process`` backend)."""
    out = tmp_path_factory.mktemp("reference")
    run(RunConfig("lighttrack", SPEC, episodes=EPISODES, env_options=STEPS), out, execution=QUIET)
    return comparable(out)


def comparable(out):
    return [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


class RemoveAfter(threading.Thread):
    """Removes ``node`` from ``cluster`` once ``path`` holds ``k`` records; ``at``: how many it held then."""

    def __init__(self, cluster, node, path, k):
        super().__init__(daemon=True)
        self.cluster, self.node, self.path, self.k = cluster, node, path, k
        self.at, self.stop = None, threading.Event()

    def run(self):
        while not self.stop.is_set():
            n = len(self.path.read_text().splitlines()) if self.path.exists() else 0
            if n >= self.k:
                self.at = n
                self.cluster.remove_node(self.node)
                return
            time.sleep(0.02)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.join(timeout=30)


@pytest.fixture
def deadline():
    """A test that has not ended within DEADLINE_S fails (a hang is what these tests are about; SIGALRM interrupts
    the wait on Ray in this, the main, thread)."""
    def expired(signum, frame):
        raise TimeoutError(f"the run did not end within {DEADLINE_S} s: it hangs")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(DEADLINE_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def test_a_lost_node_s_episodes_are_played_again_on_a_live_worker(cluster, add_node, reference, backends, deadline,
                                                                  tmp_path):
    nodes = [add_node(), add_node()]
    with RemoveAfter(cluster, nodes[0], tmp_path / "episodes.jsonl", K) as remover:
        run(RunConfig("lighttrack", SPEC, episodes=EPISODES, env_options=STEPS), tmp_path,
            execution=Execution(progress=False, workers=2, backend="ray"))
    assert remover.at is not None and remover.at < EPISODES   # the node was removed mid-run
    (backend,) = backends
    assert list(backend.lost_nodes) == [nodes[0].node_id]
    assert backend.replayed   # the lost node held episodes, played again on the other node
    records = read_records(tmp_path / "episodes.jsonl")
    assert len(records) == EPISODES and len({episode_key(r) for r in records}) == EPISODES
    assert comparable(tmp_path) == reference


def test_the_last_node_lost_ends_with_one_error_line_and_resume_completes(cluster, add_node, reference, capsys,
                                                                          deadline, tmp_path):
    from dsd_bench.cli import main

    argv = ["run", "--suite", "lighttrack", "--policy", SPEC, "--episodes", str(EPISODES), "--max-steps", "12",
            "--backend", "ray", "--ray-address", cluster.address, "--workers", "1", "--out", str(tmp_path),
            "--quiet"]
    node = add_node()
    capsys.readouterr()
    with RemoveAfter(cluster, node, tmp_path / "episodes.jsonl", K) as remover:
        assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert remover.at is not None and remover.at < EPISODES
    recorded = {episode_key(r) for r in read_records(tmp_path / "episodes.jsonl")}
    assert len(err) == 1
    m = re.fullmatch(rf"error: Ray node lost: {re.escape(node.node_ip_address)} \(node {node.node_id[:8]}\); no Ray "
                     r"worker is left \(no live node has a CPU for a new one\): (\d+) episodes? not recorded, "
                     r"\(task_id, episode, seed\) = (.*); rerun with --resume to play them", err[0])
    assert m, err[0]
    named = {tuple(map(int, t)) for t in re.findall(r"\((\d+), (\d+), (\d+)\)", m.group(2))}
    assert int(m.group(1)) == len(named) == EPISODES - len(recorded) > 0 and named.isdisjoint(recorded)
    add_node()
    assert main(argv + ["--resume"]) == 0
    records = read_records(tmp_path / "episodes.jsonl")
    assert len(records) == EPISODES and len({episode_key(r) for r in records}) == EPISODES
    assert comparable(tmp_path) == reference


def test_no_worker_left_is_an_error_of_the_package():
    from dsd_bench.errors import DSDBenchError

    assert issubclass(ray_backend.RayWorkersLostError, ray_backend.RayWorkerError)
    assert issubclass(ray_backend.RayWorkersLostError, DSDBenchError)
