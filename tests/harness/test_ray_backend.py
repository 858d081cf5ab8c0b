"""``--backend ray``: the same records as ``--backend process``; a worker killed mid-episode loses nothing; a policy
with ``act_batch`` gets batches of episodes, and a batch that kills its worker is replayed one episode per call."""

import json
import os
import textwrap

import pytest

ray = pytest.importorskip("ray")

from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import RunConfigError, episode_seeds, run  # noqa: E402

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)
KILL_SEED = episode_seeds(0, 0, 4)[1]
HELPER = textwrap.dedent(f"""
    import os

    from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy


    class KillOnce(LightTrackScriptedPolicy):
        '''The scripted policy, whose process exits in the middle of episode seed {KILL_SEED} (once: a marker file).'''

        def reset(self, task):
            super().reset(task)
            self.seed, self.calls = task.seed, 0

        def act(self, observation):
            self.calls += 1
            marker = os.path.join(os.environ["DSD_RAY_TEST_DIR"], "killed")
            if self.seed == {KILL_SEED} and self.calls == 3 and not os.path.exists(marker):
                open(marker, "w").close()
                os._exit(1)
            return super().act(observation)


    def make(suite, codec):
        return KillOnce()
""")
BATCH_HELPER = textwrap.dedent("""
    import json
    import os

    import numpy as np


    class Batching:
        '''A policy with act_batch, each chunk a function of its own observation; its process exits when it sees the
        first observation of the poison episode (poison.json; with "once", only until the marker file exists).'''

        name = "batching"

        def reset(self, task):
            pass

        def act(self, observation):
            return self.act_batch([observation])[0]

        def act_batch(self, observations, rngs=None):
            root = os.environ["DSD_RAY_TEST_DIR"]
            poison, marker = os.path.join(root, "poison.json"), os.path.join(root, "poisoned")
            if os.path.exists(poison):
                spec = json.load(open(poison))
                hit = any(np.allclose(o["state"][:3], spec["state"], atol=1e-6) for o in observations)
                if hit and not (spec["once"] and os.path.exists(marker)):
                    open(marker, "w").close()
                    os._exit(1)
            chunks = []
            for o in observations:
                chunk = np.zeros((3, 7))
                chunk[:, :3] = 0.04 * np.sin(40.0 * np.asarray(o["state"][:3], float))
                chunks.append(chunk)
            return chunks


    def make(suite, codec):
        return Batching()
""")
BATCH_SPEC = "ray_batch_helper:make"


@pytest.fixture(scope="module")
def ray_session(tmp_path_factory):
    """One local Ray for the module (the harness uses a Ray that is already initialized and leaves it running)."""
    root = tmp_path_factory.mktemp("ray")
    (root / "ray_kill_helper.py").write_text(HELPER)
    (root / "ray_batch_helper.py").write_text(BATCH_HELPER)
    env = {"PYTHONPATH": str(root), "DSD_RAY_TEST_DIR": str(root), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update({k: v for k, v in env.items() if k != "PYTHONPATH"})
    import sys

    sys.path.insert(0, str(root))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=80 * 2 ** 20,
             runtime_env={"env_vars": env})
    yield root
    ray.shutdown()
    sys.path.remove(str(root))
    for k, v in old.items():
        if k != "PYTHONPATH":
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)


def comparable(out):
    return [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def test_ray_records_equal_process_records(ray_session, tmp_path):
    process = run(RunConfig("lighttrack", "scripted", episodes=4, env_options=STEPS), tmp_path / "process",
                  execution=QUIET)
    on_ray = run(RunConfig("lighttrack", "scripted", episodes=4, env_options=STEPS), tmp_path / "ray",
                 execution=Execution(progress=False, workers=2, backend="ray"))
    assert comparable(tmp_path / "ray") == comparable(tmp_path / "process") and len(comparable(tmp_path / "ray")) == 4
    assert on_ray["overall"] == process["overall"]
    assert ray.is_initialized()   # a Ray the caller started is left running


def test_a_ray_worker_killed_mid_episode_loses_and_duplicates_nothing(ray_session, tmp_path):
    spec = "ray_kill_helper:make"
    marker = ray_session / "killed"
    marker.touch()   # the reference run (in this process) must not exit
    run(RunConfig("lighttrack", spec, episodes=4, env_options=STEPS), tmp_path / "reference", execution=QUIET)
    marker.unlink()
    run(RunConfig("lighttrack", spec, episodes=4, env_options=STEPS), tmp_path / "ray",
        execution=Execution(progress=False, workers=2, backend="ray"))
    assert marker.exists()   # one actor did die in episode seed KILL_SEED
    records = read_records(tmp_path / "ray/episodes.jsonl")
    assert len(records) == 4 and len({episode_key(r) for r in records}) == 4
    assert comparable(tmp_path / "ray") == comparable(tmp_path / "reference")


def test_an_episode_that_always_kills_its_worker_stops_the_run(ray_session, tmp_path, monkeypatch):
    from dsd_bench.harness import ray_backend

    monkeypatch.setattr(ray_backend, "MAX_WORKER_DEATHS", 1)
    (ray_session / "killed").unlink(missing_ok=True)
    with pytest.raises(ray_backend.RayWorkerError, match=rf"episode \(task_id, episode, seed\) = \(0, 1, {KILL_SEED}\) "
                                                         r"killed its Ray worker 1 times \(last: .*\); rerun with "
                                                         r"--resume"):
        run(RunConfig("lighttrack", "ray_kill_helper:make", episodes=2, env_options=STEPS), tmp_path,
            execution=Execution(progress=False, workers=1, backend="ray"))


def test_backend_arguments_are_checked(tmp_path):
    with pytest.raises(RunConfigError, match=r"backend: expected one of \['process', 'ray'\] \(ray_address only with "
                                             r"'ray'\), received backend='dask'"):
        run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path,
            execution=Execution(progress=False, backend="dask"))
    with pytest.raises(RunConfigError, match=r"received backend='process', ray_address='auto'"):
        run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path,
            execution=Execution(progress=False, ray_address="auto"))


def test_a_missing_ray_names_the_extra(monkeypatch):
    import builtins

    from dsd_bench.harness.extras import MissingExtraError
    from dsd_bench.harness.ray_backend import RayBackend

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    monkeypatch.delitem(__import__("sys").modules, "ray")
    with pytest.raises(MissingExtraError, match=r"--backend ray needs the 'ray' package: "
                                                r"pip install 'dsd-bench\[ray\]'"):
        RayBackend(None, [], 1)


def test_ray_actors_film_what_the_process_backend_films(ray_session, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    config = RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS)
    run(config, tmp_path / "process", execution=Execution(progress=False, video=2, video_size=64))
    run(config, tmp_path / "ray", execution=Execution(progress=False, workers=2, backend="ray", video=2, video_size=64))
    assert comparable(tmp_path / "ray") == comparable(tmp_path / "process")
    filmed = [r["video"] for r in comparable(tmp_path / "ray") if r.get("video")]
    assert len(filmed) == 2 and all((tmp_path / "ray" / name).stat().st_size > 1000 for name in filmed)


def _poison(root, episode: int, once: bool):
    """The batching policy's process exits on episode ``episode`` of task 0 (``once``: the first time only)."""
    from dsd_bench.suites import get_suite

    (root / "poisoned").unlink(missing_ok=True)
    suite = get_suite("lighttrack")
    env = suite.make_env(0, **STEPS)
    obs, _ = env.reset(seed=episode_seeds(0, 0, episode + 1)[episode], options=suite.reset_options(episode))
    env.close()
    (root / "poison.json").write_text(json.dumps({"state": [float(x) for x in obs["state"][:3]], "once": once}))


def test_ray_calls_carry_batches_and_record_what_the_process_backend_records(ray_session, backends, tmp_path):
    (ray_session / "poison.json").unlink(missing_ok=True)
    config = RunConfig("lighttrack", BATCH_SPEC, episodes=12, env_options=STEPS)
    run(config, tmp_path / "process", execution=QUIET)
    run(config, tmp_path / "ray", execution=Execution(progress=False, workers=2, backend="ray"))
    (backend,) = backends
    assert max(backend.batches) > 1 and sum(backend.batches) == 12 and len(backend.batches) < 12
    assert comparable(tmp_path / "ray") == comparable(tmp_path / "process") and len(comparable(tmp_path / "ray")) == 12


def test_a_batch_that_kills_its_worker_is_replayed_one_episode_per_call(ray_session, backends, tmp_path):
    config = RunConfig("lighttrack", BATCH_SPEC, episodes=6, env_options=STEPS)
    (ray_session / "poison.json").unlink(missing_ok=True)
    run(config, tmp_path / "reference", execution=QUIET)
    _poison(ray_session, 3, once=True)   # one worker: batches [0], [1], then [2, 3] dies
    run(config, tmp_path / "ray", execution=Execution(progress=False, workers=1, backend="ray"))
    assert (ray_session / "poisoned").exists()
    (backend,) = backends
    assert (0, 3, episode_seeds(0, 0, 6)[3]) in backend.replayed and max(backend.batches) > 1
    assert backend.deaths == {} and backend.suspects == set()   # no death blamed on a batch; every suspect recorded
    records = read_records(tmp_path / "ray/episodes.jsonl")
    assert len(records) == 6 and len({episode_key(r) for r in records}) == 6
    assert comparable(tmp_path / "ray") == comparable(tmp_path / "reference")


def test_a_poison_episode_in_a_batch_is_the_one_named(ray_session, tmp_path, monkeypatch):
    from dsd_bench.harness import ray_backend

    monkeypatch.setattr(ray_backend, "MAX_WORKER_DEATHS", 2)
    _poison(ray_session, 3, once=False)   # [2, 3] dies, then [3] alone twice
    seed = episode_seeds(0, 0, 6)[3]
    with pytest.raises(ray_backend.RayWorkerError, match=rf"episode \(task_id, episode, seed\) = \(0, 3, {seed}\) "
                                                         r"killed its Ray worker 2 times"):
        run(RunConfig("lighttrack", BATCH_SPEC, episodes=6, env_options=STEPS), tmp_path,
            execution=Execution(progress=False, workers=1, backend="ray"))
    (ray_session / "poison.json").unlink()
    recorded = {e for _, e, _ in map(episode_key, read_records(tmp_path / "episodes.jsonl"))}
    assert recorded >= {0, 1, 2} and 3 not in recorded   # the suspect that shared the poison's batch is recorded
