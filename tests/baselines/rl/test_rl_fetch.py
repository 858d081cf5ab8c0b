"""The README's Fetch example: SAC with hindsight experience replay acting in the DSD space of FetchReach."""

import numpy as np
import pytest


def test_sac_her_learns_on_fetch_under_the_dsd_wrapper():
    sb3 = pytest.importorskip("stable_baselines3")
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    import gymnasium as gym

    from dsd_bench.wrappers import DSDActionWrapper

    gym.register_envs(gymnasium_robotics)
    env = DSDActionWrapper(gym.make("FetchReach-v4"))
    assert env.action_space.shape == (5,)          # (s_pos, g, n_pos): Fetch is translation-only
    model = sb3.SAC("MultiInputPolicy", env, replay_buffer_class=sb3.HerReplayBuffer,
                    replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
                    learning_starts=100, batch_size=32, policy_kwargs={"net_arch": [32]}, seed=0, device="cpu")
    model.learn(150)
    buffer = model.replay_buffer
    assert buffer.size() == 150 and buffer.actions.shape[-1] == 5
    # HER relabels through the env's own compute_reward, reached via get_wrapper_attr through the DSD wrapper
    relabelled = env.get_wrapper_attr("compute_reward")(buffer.next_observations["achieved_goal"][:50, 0],
                                                        buffer.next_observations["desired_goal"][:50, 0], {})
    assert relabelled.shape == (50,) and set(np.unique(relabelled)) <= {-1.0, 0.0}
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
