"""imstwin.gym.ExcavatorEnv: Gymnasium's checker, determinism, the
episode's end, the reward."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import imstwin
import imstwin.gym
from imstwin.gym import ExcavatorEnv

from conftest import FLAT, SHORT, without_wall_clock
from test_sim import UNSTABLE

ONE_S = dict(SHORT, duration=1.0)


def test_check_env_passes():
    env = ExcavatorEnv(FLAT, ONE_S)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # The only warnings: the observation Box is unbounded (noisy sensors
    # have no hard bound), nothing about determinism, dtypes or the API.
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []


def test_registered_id_makes_the_env():
    env = gymnasium.make("imstwin/Excavator-v0", scenario=FLAT, overrides=ONE_S)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.unwrapped.observation_names[0] == "boom.position_m"
    assert len(env.unwrapped.observation_names) == env.observation_space.shape[0] == 23


def rollout(env, seed, n=60):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(123)
    out = [obs]
    rewards = []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        rewards.append(r)
        assert not term
    return np.array(out), np.array(rewards)


def test_same_seed_identical_trajectory_other_seed_differs():
    env = ExcavatorEnv(FLAT, ONE_S, dtype=np.float64)
    a, ra = rollout(env, 4)
    b, rb = rollout(env, 4)
    c, _ = rollout(env, 5)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert not np.array_equal(a, c)
    # A second env instance: the same episode.
    d, rd = rollout(ExcavatorEnv(FLAT, ONE_S, dtype=np.float64), 4)
    assert np.array_equal(a, d) and np.array_equal(ra, rd)


def test_seed_is_the_scenario_seed():
    """reset(seed=s) is the scenario on seed s: the env's episode equals a
    Sim episode on seed s with the same actions (every metric, the seed
    included)."""
    env = ExcavatorEnv(FLAT, ONE_S, dtype=np.float64)
    env.reset(seed=9)
    sim = imstwin.Sim(FLAT, ONE_S, agent="gym")
    sim.reset(9)
    a = np.array([0.3, -0.3, -0.2, 0.2, 0.0, 0.0])
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(a)
        sim.step(a)
        done = term or trunc
    assert sim.done
    assert env.metrics()["seed"] == 9
    assert without_wall_clock(env.metrics()) == without_wall_clock(sim.metrics())


def test_truncated_at_the_scenarios_end():
    env = ExcavatorEnv(FLAT, ONE_S)
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, info = env.step(np.zeros(6, np.float32))
        steps += 1
        assert not term
    assert steps == round(1.0 / 0.01)  # duration / control_dt
    assert abs(info["t_s"] - 1.0) < 1e-9
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(6, np.float32))


def test_terminated_on_a_numerical_failure():
    env = ExcavatorEnv(FLAT, UNSTABLE, failure_reward=-7.0)
    env.reset(seed=0)
    a = np.array([0, 0, 0, 0, 1, -1], np.float32)
    for _ in range(100):
        _, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert term and not trunc and r == -7.0
    assert "outside physical bounds" in info["failure"]


def test_default_reward_is_tracking_plus_energy_and_replaceable():
    env = ExcavatorEnv(FLAT, ONE_S)
    env.reset(seed=0)
    a = np.array([0.5, -0.5, 0, 0, 0, 0], np.float32)
    for _ in range(20):
        _, r, _, _, info = env.step(a)
    e = info["tracking_error_deg"]
    assert info["pump_energy_j"] > 0.0  # the boom's valve is open
    assert r == pytest.approx(-(np.dot(e, e) + 0.1 * info["pump_energy_j"] / 1e3), rel=1e-12)
    env2 = ExcavatorEnv(FLAT, ONE_S, reward=lambda i: -abs(i["tracking_error_deg"]).max())
    env2.reset(seed=0)
    for _ in range(20):
        _, r2, _, _, info2 = env2.step(a)
    assert r2 == -abs(info2["tracking_error_deg"]).max()


def test_bad_env_arguments_are_value_errors():
    with pytest.raises(ValueError, match="duration"):
        ExcavatorEnv(FLAT, {"duration": -1.0})
    env = ExcavatorEnv(FLAT, ONE_S)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="allowed: 6"):
        env.step(np.zeros(4))
