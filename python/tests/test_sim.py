"""imstwin.Sim: the step API sees what a built-in controller sees and, fed
the same commands, gives the built-in run's metrics."""

import json
import math

import numpy as np
import pytest

import imstwin
from mcap.reader import make_reader

from conftest import FLAT, SHORT, without_wall_clock
from test_pid import Pid, close

# The run of tests/runs.rs that blows up (a 5 ms physics step with a stiff
# oil and tiny dead volumes), on flat ground.
UNSTABLE = dict(
    SHORT,
    **{
        # The stiffest oil the scenario accepts (10 GPa, its physical bound)
        # in rigid lines and 1 mL dead volumes: an explicit 5 ms step
        # cannot follow the oil column, the run fails as a numerical one.
        "machine.fluid.oil_bulk_modulus_pa": 1.0e10,
        "machine.fluid.hose_bulk_modulus_pa": 1.0e12,
        "machine.fluid.air_fraction": 0.0,
        "machine.bucket.cylinder.dead_volume_a_m3": 1.0e-6,
        "machine.bucket.cylinder.dead_volume_b_m3": 1.0e-6,
        "sim.physics_dt": 0.005,
        "sim.hydraulic_substep": 0.005,
    },
)


def drive(sim, controller, seed):
    """Run one episode of `sim` with a Python controller object in the loop."""
    obs, info = sim.reset(seed)
    for j, nom in sim.nominal().items():
        controller.reset(j, nom)
    ticks = 0
    while not sim.done:
        cmd = {j: controller.tick(j, obs["measurements"][j], obs["references"][j]) for j in sim.joints}
        obs, info = sim.step(cmd)
        ticks += 1
    return ticks, obs, info


def test_python_pid_through_sim_gives_the_builtin_pid():
    """The agent path (stop at the tick, commands from Python, finish the
    step) is the built-in controller's path: the Python PID of test_pid.py
    through Sim gives `pid`'s metrics within 1e-9 (in fact bit for bit)."""
    o = dict(SHORT, seed=3)
    gains = imstwin.load(FLAT, o)["controller"]["pid"]
    want = without_wall_clock(imstwin.run(FLAT, "pid", o))
    sim = imstwin.Sim(FLAT, o, agent="pid")
    ticks, _, info = drive(sim, Pid(gains), seed=3)
    got = without_wall_clock(sim.metrics())
    close(got, want, 1e-9)
    assert got == want
    # One step per control period, truncated at the scenario's end.
    assert ticks == round(2.0 / sim.control_dt_s) and info["truncated"] and info["failure"] is None
    assert math.isclose(info["t_s"], 2.0, abs_tol=1e-9)


def test_sim_observations_are_what_a_controller_ticks_on():
    """Sim's observations at each tick equal the Measurement and Reference
    a Python controller's tick gets in imstwin.run (same seed, same
    commands), so the sensor model (noise, quantisation, hold) is in both."""
    seen = {}

    class Spy:
        def reset(self, joint, nominal):
            pass

        def tick(self, joint, m, r):
            seen.setdefault(joint, []).append((m, r))
            return (0.1, -0.1) if m.t > 0.5 else (0.0, 0.0)

    o = dict(SHORT, seed=11)
    imstwin.run(FLAT, Spy(), o)
    sim = imstwin.Sim(FLAT, o)
    obs, info = sim.reset(11)
    k = 0
    differs = 0
    while not sim.done:
        differs += obs["measurements"]["arm"].p_a_pa != info["privileged"]["joints"]["arm"]["p_a_pa"]
        for j in sim.joints:
            assert (obs["measurements"][j], obs["references"][j]) == seen[j][k], (j, k)
        u = (0.1, -0.1) if obs["t_s"] > 0.5 else (0.0, 0.0)
        obs, info = sim.step([u] * len(sim.joints))
        k += 1
    assert k == len(seen["boom"])
    # The sensors are not the truth (quantised, noisy): the observation is
    # the sensor model's, not the privileged state.
    assert differs > k // 2


def test_same_seed_same_episode_other_seed_other_noise():
    sim = imstwin.Sim(FLAT, SHORT)

    def episode(seed):
        obs, _ = sim.reset(seed)
        out = []
        while not sim.done:
            obs, info = sim.step([0.2, -0.2, 0.0, 0.0, -0.1, 0.1])
            out.append((obs["measurements"]["arm"].p_a_pa, info["privileged"]["joints"]["arm"]["q_rad"]))
        return out

    a, b, c = episode(5), episode(5), episode(6)
    assert a == b
    assert [x for x, _ in a] != [x for x, _ in c]  # the sensor noise differs


def test_privileged_state_is_the_truth_the_sensors_measure():
    sim = imstwin.Sim(FLAT, SHORT)
    obs, info = sim.reset(0)
    p = info["privileged"]
    sc = imstwin.load(FLAT, SHORT)["sensors"]
    for j in sim.joints:
        m, t = obs["measurements"][j], p["joints"][j]
        # Within the noise (3 sigma) and quantisation of the sensor model.
        tol_x = 4 * sc["position_noise_m"] + sc["position_quantum_m"] + 1e-12
        tol_p = 4 * sc["pressure_noise_pa"] + sc["pressure_quantum_pa"] + 1e-6
        assert abs(m.position_m - t["x_m"]) <= tol_x, j
        assert abs(m.p_a_pa - t["p_a_pa"]) <= tol_p, j
    assert p["t_s"] == 0.0 and "pump_energy_j" in p


def test_bad_sim_arguments_raise_value_error_with_the_cli_message(cli):
    import subprocess

    with pytest.raises(ValueError) as e:
        imstwin.Sim(FLAT, {"duration": -1.0})
    p = subprocess.run([str(cli), "run", str(FLAT), "--set", "duration=-1.0"], capture_output=True, text=True)
    assert p.returncode == 2 and str(e.value) in p.stderr
    sim = imstwin.Sim(FLAT, SHORT)
    with pytest.raises(RuntimeError, match="call reset"):
        sim.step([0.0] * 6)
    sim.reset(1)
    with pytest.raises(ValueError, match="5 numbers given; allowed: 6"):
        sim.step([0.0] * 5)
    with pytest.raises(ValueError, match="missing bucket"):
        sim.step({"boom": (0, 0), "arm": (0, 0)})
    with pytest.raises(ValueError, match="seed -1"):
        sim.reset(-1)


def test_numerical_failure_ends_the_episode_with_its_message(tmp_path):
    out = tmp_path / "ep{episode}.mcap"
    sim = imstwin.Sim(FLAT, UNSTABLE, out=out)
    sim.reset(0)
    info = {}
    steps = 0
    while not sim.done:
        _, info = sim.step([0.0, 0.0, 0.0, 0.0, 1.0, -1.0])
        steps += 1
    assert steps < 50 and not info["truncated"]
    assert info["failure"].startswith("simulation failed at t = ")
    assert sim.metrics()["failure"] == info["failure"]
    with pytest.raises(RuntimeError, match="episode is over"):
        sim.step([0.0] * 6)
    # The episode's MCAP is finished and its metrics say so.
    with open(tmp_path / "ep1.mcap", "rb") as f:
        att = {a.name: a.data for a in make_reader(f).iter_attachments()}
    assert json.loads(att["metrics.json"])["failure"] == info["failure"]


def test_sim_mcap_per_episode(tmp_path):
    sim = imstwin.Sim(FLAT, dict(SHORT, duration=0.5), agent="myagent", out=tmp_path / "ep{episode}.mcap")
    for seed in (1, 2):
        sim.reset(seed)
        while not sim.done:
            sim.step([0.0] * 6, telemetry={"boom": {"s1": 0.5}})
    for k in (1, 2):
        with open(tmp_path / f"ep{k}.mcap", "rb") as f:
            r = make_reader(f)
            att = {a.name: json.loads(a.data) for a in r.iter_attachments() if a.name == "metrics.json"}
        m = att["metrics.json"]
        assert m["controller"] == "myagent" and m["seed"] == k and not m["interrupted"]
        assert math.isclose(m["duration_s"], 0.5, abs_tol=1e-9)
        with open(tmp_path / f"ep{k}.mcap", "rb") as f:
            s1 = [json.loads(m.data)["s1"] for _, _, m in make_reader(f).iter_messages(topics=["/control/boom"])]
        assert s1[-1] == 0.5


def test_an_abandoned_episode_leaves_a_finished_mcap(tmp_path):
    """An exception in the agent's own loop drops the Sim: its episode's
    MCAP is finished and marked interrupted, not left as .partial."""
    out = tmp_path / "ep.mcap"

    def agent_loop():
        sim = imstwin.Sim(FLAT, SHORT, out=out)
        sim.reset(0)
        for _ in range(30):
            sim.step([0.0] * 6)
        raise KeyError("policy bug")

    with pytest.raises(KeyError):
        agent_loop()
    import gc

    gc.collect()
    assert out.exists() and not (tmp_path / "ep.mcap.partial").exists()
    with open(out, "rb") as f:
        att = {a.name: a.data for a in make_reader(f).iter_attachments()}
    m = json.loads(att["metrics.json"])
    assert m["interrupted"] is True and math.isclose(m["duration_s"], 0.3, abs_tol=1e-9)


def test_replaying_the_builtin_c1_commands_through_sim_gives_its_run(tmp_path):
    """The commands C1 gave at each tick (its MCAP's /control/JOINT, logged
    at the 100 Hz control rate, JSON floats that read back exactly),
    replayed through Sim on the same seed, give C1's run: every metric but
    the ones C1's own telemetry makes (funnel counts, saturation time)."""
    o = dict(SHORT, seed=2)
    out = tmp_path / "c1.mcap"
    want = imstwin.run(FLAT, "c1", o, out=out)
    sim = imstwin.Sim(FLAT, o, agent="c1")
    cmds = {}
    with open(out, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(topics=[f"/control/{j}" for j in sim.joints]):
            x = json.loads(m.data)
            cmds.setdefault(ch.topic.split("/")[-1], {})[round(x["t_s"] / sim.control_dt_s)] = (x["u_a"], x["u_b"])
    obs, _ = sim.reset(2)
    k = 0
    while not sim.done:
        obs, _ = sim.step({j: cmds[j][k] for j in sim.joints})
        k += 1
    got = sim.metrics()
    for m in (got, want):
        for jm in m["joints"].values():
            for key in ("funnel_violations", "saturated_time_s", "saturated_violations"):
                jm.pop(key)
    assert want["joints"]["boom"]["mae_deg"] > 0.0
    assert without_wall_clock(got) == without_wall_clock(want)


def test_close_finishes_the_episode(tmp_path):
    out = tmp_path / "ep.mcap"
    with imstwin.Sim(FLAT, SHORT, out=out) as sim:
        sim.reset(0)
        sim.step([0.0] * 6)
    with open(out, "rb") as f:
        att = {a.name: a.data for a in make_reader(f).iter_attachments()}
    assert json.loads(att["metrics.json"])["interrupted"] is True
    with pytest.raises(RuntimeError, match="closed"):
        sim.step([0.0] * 6)
    # A new episode after close.
    sim.reset(1)
    sim.step([0.0] * 6)
    sim.close()


def test_step_many_is_each_sims_own_step():
    """SimCore.step_many (the GIL released, rayon's threads) gives each Sim
    what its own step gives, bit for bit."""
    from imstwin import _core

    over = dict(SHORT, duration=0.3)
    together = [imstwin.Sim(FLAT, over) for _ in range(3)]
    alone = [imstwin.Sim(FLAT, over) for _ in range(3)]
    for k, (a, b) in enumerate(zip(together, alone)):
        a.reset(seed=20 + k)
        b.reset(seed=20 + k)
    rng = np.random.default_rng(2)
    for _ in range(30):
        cmd = rng.uniform(-0.5, 0.5, size=(3, 6))
        status, obs, truth = _core.SimCore.step_many([s._core for s in together], cmd.ravel().tolist())
        per_obs, per_truth = len(obs) // 3, len(truth) // 3
        for k, b in enumerate(alone):
            st, o, t = b._core.step(cmd[k].tolist())
            assert status[k] == st
            assert obs[k * per_obs : (k + 1) * per_obs] == o and truth[k * per_truth : (k + 1) * per_truth] == t
    with pytest.raises(ValueError, match="given twice"):
        _core.SimCore.step_many([together[0]._core, together[0]._core], [0.0] * 12)
