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

from conftest import FLAT, ROOT, SHORT, without_wall_clock
from test_sim import UNSTABLE

ONE_S = dict(SHORT, duration=1.0)


def test_check_env_passes_with_rgb_array():
    env = gymnasium.make("imstwin/Excavator-v0", scenario=FLAT, overrides=ONE_S, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # The only warnings: the reference's velocity and acceleration are
    # unbounded (the scenario's waypoints set them, not the physics);
    # nothing about determinism, dtypes, rendering or the API.
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []
    low, high = env.observation_space.low, env.observation_space.high
    names = env.unwrapped.observation_names
    unbounded = {n for n, lo, hi in zip(names, low, high) if not (np.isfinite(lo) and np.isfinite(hi))}
    assert unbounded == {f"{j}.{f}" for j in env.unwrapped.joints for f in ("ref_velocity_m_s", "ref_accel_m_s2")}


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


# -- Gymnasium conventions -------------------------------------------------


def test_render_rgb_array_is_the_twin_now():
    env = ExcavatorEnv(FLAT, ONE_S, render_mode="rgb_array")
    assert ExcavatorEnv(FLAT, ONE_S).render() is None
    env.reset(seed=0)
    a = env.render()
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8
    assert a.std() > 20  # a picture, not a blank frame
    for _ in range(60):  # the boom raised: another picture
        env.step(np.array([0.6, -0.6, 0, 0, 0, 0]))
    b = env.render()
    assert b.shape == a.shape and np.mean(a != b) > 0.01
    with pytest.raises(ValueError, match="human"):
        ExcavatorEnv(FLAT, ONE_S, render_mode="human")


def test_max_episode_steps_is_registered_and_the_scenarios():
    env = gymnasium.make("imstwin/Excavator-v0")
    assert env.spec.max_episode_steps == 1200 == env.unwrapped.max_episode_steps
    short = imstwin.gym.make(FLAT, ONE_S)
    assert short.spec.max_episode_steps == 100 == short.unwrapped.max_episode_steps
    short.reset(seed=0)
    n, trunc = 0, False
    while not trunc:
        _, _, _, trunc, info = short.step(np.zeros(6, np.float32))
        n += 1
    assert n == 100 and abs(info["t_s"] - 1.0) < 1e-9
    assert imstwin.gym.episode_steps("heldout/minimal") == round(
        imstwin.load("heldout/minimal")["duration"] / imstwin.load("heldout/minimal")["sim"]["control_dt"]
    )


def test_reset_options_override_one_episode():
    env = ExcavatorEnv(FLAT, ONE_S, privileged_info=True)
    _, info = env.reset(seed=1, options={"overrides": {"payload.mass_kg": 300.0, "duration": 0.5}})
    assert env.sim.duration_s == 0.5
    steps, trunc = 0, False
    while not trunc:
        _, _, _, trunc, info = env.step(np.zeros(6))
        steps += 1
    assert steps == 50 and info["privileged"]["payload_kg"] == 300.0
    assert env.metrics()["duration_s"] == pytest.approx(0.5)
    # The next episode without options is the env's own again.
    obs, info = env.reset(seed=1)
    env.step(np.zeros(6))
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["privileged"]["payload_kg"] == 0.0 and env.sim.duration_s == 1.0
    with pytest.raises(ValueError, match="allowed: overrides"):
        env.reset(options={"payload": 3})
    with pytest.raises(ValueError, match="payload.mass_kg"):
        env.reset(options={"overrides": {"payload.mass_kg": -5.0}})
    with pytest.raises(ValueError, match="keeps the Sim's model"):
        env.reset(options={"overrides": {"machine.mjcf": str(ROOT / "mjcf" / "knuckle-scene.xml")}})


def test_observation_bounds_are_the_physics_and_hold():
    env = ExcavatorEnv(FLAT, dict(SHORT, duration=6.0), dtype=np.float64, privileged_info=True)
    low, high = env.observation_space.low, env.observation_space.high
    names = env.observation_names
    obs, info = env.reset(seed=2)
    nominal = env.sim.nominal()
    for j in env.joints:
        stroke = nominal[j]["stroke_m"]
        lo, hi = low[names.index(f"{j}.ref_position_m")], high[names.index(f"{j}.ref_position_m")]
        assert (lo, hi) == (-0.01, stroke + 0.01)
        # 10 sigma of 0.5 mm / 3 and one quantum of 1.53e-5 m beyond it.
        assert high[names.index(f"{j}.position_m")] == pytest.approx(stroke + 0.01 + 10 * 0.5e-3 / 3 + 1.53e-5)
        assert high[names.index(f"{j}.p_a_mpa")] == pytest.approx(100.0 + (10 * 0.07e6 / 3 + 610.0) / 1e6)
    assert low[names.index("progress")] == 0.0 and high[names.index("progress")] == 1.0
    # Full valve commands drive the pistons into their end stops: every
    # bounded entry stays strictly inside (a clipped one would sit on it).
    bounded = np.isfinite(low) & np.isfinite(high)
    bounded[names.index("progress")] = False
    a = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])  # boom out, arm in, bucket out, full
    trunc, at_stop = False, set()
    while not trunc:
        obs, _, term, trunc, info = env.step(a)
        assert not term, info["failure"]
        assert np.all(obs[bounded] > low[bounded]) and np.all(obs[bounded] < high[bounded])
        for j in env.joints:
            x = info["privileged"]["joints"][j]["x_m"]
            if x < 0.002 or x > nominal[j]["stroke_m"] - 0.002:
                at_stop.add(j)
    assert at_stop, "no piston reached an end stop: the test shows nothing"


def rollout_actions(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc))
    return out


def test_pickle_and_state_continue_the_episode_bit_for_bit():
    import pickle

    env = ExcavatorEnv(FLAT, ONE_S, dtype=np.float64)
    env.reset(seed=5)
    rng = np.random.default_rng(3)
    acts = rng.uniform(-0.5, 0.5, size=(40, 6))
    rollout_actions(env, acts[:20])
    copy = pickle.loads(pickle.dumps(env))
    state = env.get_state()
    fresh = ExcavatorEnv(FLAT, ONE_S, dtype=np.float64)
    fresh.set_state(state)
    want = rollout_actions(env, acts[20:])
    for other in (copy, fresh):
        got = rollout_actions(other, acts[20:])
        for (o1, r1, *_), (o2, r2, *_) in zip(want, got):
            assert np.array_equal(o1, o2) and r1 == r2
        assert without_wall_clock(other.metrics()) == without_wall_clock(env.metrics())
    # np_random too: the next seedless reset draws the same episode.
    o1, _ = env.reset()
    o2, _ = copy.reset()
    assert np.array_equal(o1, o2) and env.sim.seed == copy.sim.seed
    # Before any reset: nothing to replay.
    pickle.loads(pickle.dumps(ExcavatorEnv(FLAT, ONE_S)))


def abs_reward(info):
    return -float(np.abs(info["tracking_error_deg"]).sum())


@pytest.mark.parametrize("parallel,reward", [(True, None), (False, None), (True, abs_reward)])
def test_vector_env_is_n_envs_bit_for_bit(parallel, reward):
    over = dict(SHORT, duration=0.2)
    n = 3
    vec = imstwin.gym.make_vec(n, FLAT, over, reward=reward, dtype=np.float64, parallel=parallel)
    singles = [ExcavatorEnv(FLAT, over, reward=reward, dtype=np.float64) for _ in range(n)]
    obs, infos = vec.reset(seed=10)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=10 + i)
        assert np.array_equal(obs[i], o)
    rng = np.random.default_rng(1)
    autoreset = np.zeros(n, bool)
    ended = 0
    for _ in range(25):  # an episode is 20 steps: across the autoreset
        a = rng.uniform(-0.5, 0.5, size=(n, 6))
        obs, r, term, trunc, infos = vec.step(a)
        for i, e in enumerate(singles):
            if autoreset[i]:
                o, _ = e.reset()
                ri, ti, tri = 0.0, False, False
            else:
                o, ri, ti, tri, info = e.step(a[i])
                assert np.array_equal(infos["tracking_error_deg"][i], info["tracking_error_deg"])
            assert np.array_equal(obs[i], o) and r[i] == ri and term[i] == ti and trunc[i] == tri
        autoreset = term | trunc
        ended += int(trunc.sum())
    assert ended == n
    assert vec.observation_space.shape == (n, 23) and vec.action_space.shape == (n, 6)


def test_vector_env_through_gymnasium_make_vec():
    envs = gymnasium.make_vec("imstwin/Excavator-v0", num_envs=2, vectorization_mode="vector_entry_point", overrides=ONE_S)
    obs, _ = envs.reset(seed=0)
    obs, r, term, trunc, _ = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 23) and r.shape == (2,)


def draw_payload(rng):
    return {"payload.mass_kg": float(rng.uniform(0.0, 400.0))}


def test_episode_overrides_randomise_every_episode_autoresets_included():
    over = dict(SHORT, duration=0.1)
    env = ExcavatorEnv(FLAT, over, episode_overrides=draw_payload, privileged_info=True)
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.zeros(6))
    first = info["privileged"]["payload_kg"]
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.zeros(6))
    assert info["privileged"]["payload_kg"] == first == env._episode["overrides"]["payload.mass_kg"] > 0
    vec = imstwin.gym.make_vec(2, FLAT, over, episode_overrides=draw_payload)
    vec.reset(seed=0)
    drawn = [e._episode["overrides"]["payload.mass_kg"] for e in vec.envs]
    assert drawn[0] != drawn[1]
    for _ in range(11):  # an episode is 10 steps: then autoreset draws again
        vec.step(np.zeros((2, 6)))
    again = [e._episode["overrides"]["payload.mass_kg"] for e in vec.envs]
    assert again[0] != drawn[0] and again[1] != drawn[1]
    # Explicit per-env overrides in reset's options.
    vec.reset(seed=0, options={"overrides": [{"payload.mass_kg": 10.0}, {"payload.mass_kg": 20.0}]})
    assert [e._episode["overrides"]["payload.mass_kg"] for e in vec.envs] == [10.0, 20.0]
