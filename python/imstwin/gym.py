"""The Gymnasium environment of the twin: ``imstwin/Excavator-v0``.

    import gymnasium, imstwin.gym
    env = gymnasium.make("imstwin/Excavator-v0", render_mode="rgb_array")
    # or, without importing first: gymnasium.make("imstwin.gym:imstwin/Excavator-v0", ...)
    # another scenario, with its own episode length registered:
    env = imstwin.gym.make("dig-cycle")
    # N environments stepped in Rust on the cores (the GIL released):
    envs = imstwin.gym.make_vec(4)

One ``step`` is one control period of the scenario (``sim.control_dt``,
10 ms in the shipped scenarios): the action is applied at the control tick
and held, as a built-in controller's commands are. See docs/python.md for
the spaces (units and bounds), the reward and the episode's end.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Mapping, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core, find_shipped
from ._sim import FAILED, RUNNING, TRUNCATED, Sim

ENV_ID = "imstwin/Excavator-v0"
#: The registered episode length: the default scenario's (flat ground,
#: 12 s at 10 ms). Another scenario: :func:`make` registers its own.
DEFAULT_MAX_EPISODE_STEPS = 1200

#: Per joint in the observation, in this order (then the globals).
OBS_JOINT = (
    "position_m",  # measured piston position [m] (sensor model)
    "ref_position_m",  # piston reference [m]
    "error_mm",  # measured - reference piston position [mm] (docs/mcap.md, "Sign convention")
    "ref_velocity_m_s",  # piston reference velocity [m/s]
    "ref_accel_m_s2",  # piston reference acceleration [m/s^2]
    "p_a_mpa",  # measured chamber A pressure, gauge [MPa]
    "p_b_mpa",  # measured chamber B pressure, gauge [MPa]
)
#: After the joints: the measured supply pressure (the first joint's
#: sensor) [MPa] and the episode's progress t / duration [-].
OBS_GLOBAL = ("p_s_mpa", "progress")

#: How far beyond a physical bound a measurement may lie: this many sigma of
#: the sensor's Gaussian noise (a draw beyond it has probability 1.5e-23).
NOISE_SIGMAS = 10.0

_FIELDS = list(_core.SimCore.obs_fields())
_TG, _TJ = (list(x) for x in _core.SimCore.truth_fields())


def tracking_energy_reward(info: Mapping[str, Any], w_track_per_deg2: float = 1.0, w_energy_per_kj: float = 0.1) -> float:
    """The default reward of one control period:

        r = -(w_track * sum_j e_j^2 + w_energy * E_pump)

    e_j: the TRUE tracking error of joint j at the end of the period,
    q_j - q_ref_j [deg] (true - reference); E_pump: the pump's energy over
    the period [kJ] (the hydraulic ledger). w_track = 1 /deg^2, w_energy =
    0.1 /kJ: on flat ground C1 (errors ~0.1 deg, pump ~10-30 kW) scores both
    terms at a similar size."""
    return -(w_track_per_deg2 * _sum_sq(info["tracking_error_deg"]) + w_energy_per_kj * info["pump_energy_j"] / 1e3)


def _sum_sq(e: Any) -> Any:
    """sum_j e_j^2, joint after joint (so that the vector env's whole-array
    form, over the rows of a 2-D array, gives the same bits)."""
    e = np.asarray(e)
    acc = e[..., 0] * e[..., 0]
    for j in range(1, e.shape[-1]):
        acc = acc + e[..., j] * e[..., j]
    return acc if acc.ndim else float(acc)


def _noise_margin(sensors: Mapping[str, Any], band: float, quantum: float) -> float:
    """The largest deviation of a measurement from the truth: the noise
    (NOISE_SIGMAS sigma of a Gaussian whose 3 sigma is `band`, or a uniform
    draw's `band`) plus the quantisation's half step (a whole step kept)."""
    if sensors.get("noise_shape") == "uniform":
        noise = band
    else:
        noise = NOISE_SIGMAS * band / 3.0
    return noise + quantum


class ExcavatorEnv(gymnasium.Env):
    """The twin's excavator front as a Gymnasium environment.

    scenario: a scenario file, a shipped scenario's name
        (:func:`imstwin.scenarios`) or a dict (default: the shipped flat
        ground); overrides as for :func:`imstwin.run`.
    reward: ``f(info) -> float`` replacing :func:`tracking_energy_reward`
        (``info`` is the step's info dict: ``tracking_error_deg``,
        ``pump_energy_j``, ``throttle_loss_j``, ``action``, ...).
    failure_reward: the reward of the step on which a numerical failure
        terminates the episode.
    dtype: of both spaces (float32 by default; float64 keeps every digit).
    privileged_info: also put the whole true state in ``info["privileged"]``
        (costs ~10 us a step).
    out: an MCAP per episode (``{episode}`` numbers them).
    render_mode: None or ``"rgb_array"`` (:meth:`render` returns the
        picture of the twin now, drawn by the OSMesa renderer).
    episode_overrides: ``f(np_random) -> overrides``, drawn at every reset
        that gives no ``options["overrides"]`` (autoresets included): domain
        randomisation per episode, reproducible from the reset's seed.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        scenario: str | os.PathLike | Mapping[str, Any] | None = None,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        reward: Callable[[Mapping[str, Any]], float] | None = None,
        failure_reward: float = -100.0,
        dtype: Any = np.float32,
        privileged_info: bool = False,
        out: str | os.PathLike | None = None,
        render_mode: str | None = None,
        episode_overrides: Callable[[np.random.Generator], Mapping[str, Any]] | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"render_mode {render_mode!r}: allowed: None, 'rgb_array' (headless OSMesa; "
                "'human' needs a display the twin does not open: show the rgb_array, or use out= for an MCAP per episode)"
            )
        if scenario is None:
            scenario = find_shipped("scenarios/flat-ground.toml")
        self._args = dict(
            scenario=os.fspath(scenario) if isinstance(scenario, os.PathLike) else scenario,
            overrides=overrides,
            reward=reward,
            failure_reward=failure_reward,
            dtype=np.dtype(dtype).name,
            privileged_info=privileged_info,
            render_mode=render_mode,
            episode_overrides=episode_overrides,
        )
        self.episode_overrides = episode_overrides
        self.sim = Sim(scenario, overrides, agent="gym", out=out)
        self._core = self.sim._core
        self.joints = self.sim.joints
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.sim.control_dt_s)))
        n = len(self.joints)
        self.reward_fn = reward or tracking_energy_reward
        self.failure_reward = float(failure_reward)
        self.privileged_info = privileged_info
        self._dtype = np.dtype(dtype)
        #: Episode length in steps (control periods) of the scenario.
        self.max_episode_steps = int(round(self.sim.duration_s / self.sim.control_dt_s))
        #: Action: [u_a, u_b] per joint in :attr:`joints` order, each in [-1, 1].
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=self._dtype)
        low, high = self._bounds()
        self._low, self._high = low, high
        self.observation_space = spaces.Box(low.astype(self._dtype), high.astype(self._dtype), dtype=self._dtype)
        #: Names of the observation's entries ("boom.position_m", ..., "progress").
        self.observation_names = [f"{j}.{f}" for j in self.joints for f in OBS_JOINT] + list(OBS_GLOBAL)
        # The observation and info are made in Rust (SimCore.env_*), clipped there.
        self._dim = n * len(OBS_JOINT) + len(OBS_GLOBAL)
        self._core.set_env_bounds(low.tolist(), high.tolist())
        self._done = True
        # The episode as it was made (for get_state / pickling).
        self._episode: dict | None = None

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The observation's bounds where the twin bounds it: pistons within
        their strokes (the MJCF's tendon ranges) and the end stops' give,
        pressures within the twin's physical range (beyond either, the
        episode fails), each widened by the sensors' noise; the reference's
        velocity and acceleration are the scenario's, not bounded."""
        b = self._core.bounds()
        sensors = b["sensors"]
        over = b["overrun_m"]
        dx = _noise_margin(sensors, sensors["position_noise_m"], sensors["position_quantum_m"])
        dp = _noise_margin(sensors, sensors["pressure_noise_pa"], sensors["pressure_quantum_pa"])
        p_lo, p_hi = (b["pressure_min_pa"] - dp) / 1e6, (b["pressure_max_pa"] + dp) / 1e6
        low, high = [], []
        for stroke in b["stroke_m"]:
            x_lo, x_hi = -over - dx, stroke + over + dx
            r_lo, r_hi = -over, stroke + over
            low += [x_lo, r_lo, (x_lo - r_hi) * 1e3, -np.inf, -np.inf, p_lo, p_lo]
            high += [x_hi, r_hi, (x_hi - r_lo) * 1e3, np.inf, np.inf, p_hi, p_hi]
        low += [p_lo, 0.0]
        high += [p_hi, 1.0]
        return np.array(low), np.array(high)

    def _parse(self, status: int, buf: bytes, action: np.ndarray | None) -> tuple[np.ndarray, dict]:
        """The observation and info from the Sim's env view (computed in
        Rust, the same code as the vector env's: the observation clipped to
        the bounds, which only a measurement beyond NOISE_SIGMAS sigma or
        the state that failed an episode reaches)."""
        v = np.frombuffer(buf, dtype="<f8")
        d, n = self._dim, len(self.joints)
        info = {
            "t_s": float(v[d]),
            # true - reference joint angle [deg] (docs/mcap.md, "Sign convention")
            "tracking_error_deg": v[d + 1 : d + 1 + n].copy(),
            "pump_energy_j": float(v[d + 1 + n]),
            "throttle_loss_j": float(v[d + 2 + n]),
            "action": action,
            "failure": self._core.failure if status == FAILED else None,
        }
        if self.privileged_info:
            truth = self._core.truth()
            info["privileged"] = {
                **dict(zip(_TG, truth[: len(_TG)])),
                "joints": {
                    j: dict(zip(_TJ, truth[len(_TG) + i * len(_TJ) : len(_TG) + (i + 1) * len(_TJ)]))
                    for i, j in enumerate(self.joints)
                },
            }
        return v[:d].astype(self._dtype), info

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """A new episode. ``seed`` is the twin's seed itself (``reset(seed=7)``
        is the scenario run with ``seed = 7``: its sensor noise and, for an
        as-built machine, the machine drawn) and seeds the env's
        ``np_random``; without a seed the next episode's seed is drawn from
        ``np_random``.

        ``options={"overrides": {...}}``: overrides for this episode only,
        on top of the env's (as for :func:`imstwin.run`): per-episode
        randomisation, e.g. ``{"payload.mass_kg": 250.0,
        "sensors.position_noise_m": 1e-3, "machine.build": "datasheet"}``.
        Without them, ``episode_overrides(np_random)`` if the env has one.
        The observation's bounds stay the env's."""
        super().reset(seed=seed)
        options = dict(options or {})
        overrides = options.pop("overrides", None)
        if options:
            raise ValueError(f"reset options: unknown key(s) {sorted(options)}; allowed: overrides")
        twin_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        if overrides is None and self.episode_overrides is not None:
            overrides = dict(self.episode_overrides(self.np_random))
        return self._start(twin_seed, overrides)

    def _start(self, twin_seed: int, overrides: Any) -> tuple[np.ndarray, dict]:
        self._done = True
        self._episode = None
        status, buf = self.sim._reset_raw(twin_seed, overrides, env=True)
        self._episode = {"seed": twin_seed, "overrides": overrides, "actions": []}
        self._done = status != RUNNING
        return self._parse(status, buf, None)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self._action(action)
        out = self._core.env_step(a.tolist())
        self._episode["actions"].append(a)
        return self._finish(out, a)

    def _action(self, action: Any) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if self._done:
            raise RuntimeError("ExcavatorEnv.step: the episode is over: call reset()")
        if a.shape[0] != self.action_space.shape[0]:
            raise ValueError(
                f"action: {a.shape[0]} numbers; allowed: {self.action_space.shape[0]} ([u_a, u_b] per joint {', '.join(self.joints)}, in [-1, 1])"
            )
        return a

    def _finish(self, out: tuple[int, bytes], a: np.ndarray) -> tuple:
        status, buf = out
        obs, info = self._parse(status, buf, a)
        terminated = status == FAILED
        truncated = status == TRUNCATED
        self._done = terminated or truncated
        reward = self.failure_reward if terminated else float(self.reward_fn(info))
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """With ``render_mode="rgb_array"``: the twin now, ``(height, width,
        3)`` uint8 (the scenario's camera and ``snapshots.width`` x
        ``snapshots.height``, the cylinders and the scene's overlay drawn);
        else None."""
        if self.render_mode != "rgb_array":
            return None
        return self.sim.render()

    def metrics(self) -> dict:
        """The episode's metrics so far (the metrics JSON's contract)."""
        return self.sim.metrics()

    def close(self) -> None:
        self.sim.close()

    # -- state -------------------------------------------------------------
    #
    # The twin is deterministic: an episode is its seed, its overrides and
    # the actions taken, so the state is those, and setting it replays them
    # (bit for bit the same twin; about 1/15,000 s per step replayed).

    def get_state(self) -> dict:
        """The env's state: the current episode (seed, overrides, actions so
        far) and ``np_random``'s state; plain data (picklable)."""
        episode = None
        if self._episode is not None:
            episode = {
                "seed": self._episode["seed"],
                "overrides": self._episode["overrides"],
                "actions": [a.copy() for a in self._episode["actions"]],
            }
        rng = None if self._np_random is None else self._np_random.bit_generator.state
        return {"episode": episode, "np_random": rng}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Put the env in ``state`` (from :meth:`get_state` of an env made
        with the same arguments): the episode rebuilt and its actions
        replayed, then ``np_random`` restored."""
        ep = state.get("episode")
        if ep is not None:
            self._start(int(ep["seed"]), ep["overrides"])
            for a in ep["actions"]:
                a = self._action(a)
                self._finish(self._core.env_step(a.tolist()), a)
                self._episode["actions"].append(a)
        rng = state.get("np_random")
        if rng is not None:
            self.np_random  # makes the generator
            self._np_random.bit_generator.state = rng

    def __getstate__(self) -> dict:
        # `out` is left behind: a copy writing the same MCAP would clobber it.
        return {"args": self._args, "state": self.get_state()}

    def __setstate__(self, d: dict) -> None:
        self.__init__(**d["args"])
        self.set_state(d["state"])


class ExcavatorVectorEnv(VectorEnv):
    """``num_envs`` :class:`ExcavatorEnv` stepped together: every env's
    physics for the period in Rust, on the threads of rayon's pool (one per
    core; ``RAYON_NUM_THREADS`` sets it) with the GIL released
    (``SimCore.step_many``); the observations as one matrix product, the
    default reward vectorised. Autoreset ``NEXT_STEP`` (Gymnasium's
    default): the step after an env's episode ended resets it (its action
    ignored, reward 0). Arguments as for :class:`ExcavatorEnv`; ``parallel=
    False`` steps the envs one after another (the same numbers)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        num_envs: int,
        scenario: str | os.PathLike | Mapping[str, Any] | None = None,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        reward: Callable[[Mapping[str, Any]], float] | None = None,
        failure_reward: float = -100.0,
        dtype: Any = np.float32,
        render_mode: str | None = None,
        parallel: bool = True,
        max_episode_steps: int | None = None,
        episode_overrides: Callable[[np.random.Generator], Mapping[str, Any]] | None = None,
    ):
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs {num_envs!r}: allowed: an integer >= 1")
        self.envs = [
            ExcavatorEnv(
                scenario,
                overrides,
                reward,
                failure_reward,
                dtype,
                render_mode=render_mode,
                episode_overrides=episode_overrides,
            )
            for _ in range(num_envs)
        ]
        e0 = self.envs[0]
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.parallel = bool(parallel)
        self.joints = e0.joints
        self.observation_names = e0.observation_names
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(e0.observation_space, num_envs)
        self.action_space = batch_space(e0.action_space, num_envs)
        self.metadata = dict(self.metadata, render_fps=e0.metadata["render_fps"])
        self._dtype = e0._dtype
        self._cores = [e._core for e in self.envs]
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._default_reward = reward is None
        self.failure_reward = float(failure_reward)
        #: Steps after which an episode is truncated (as gymnasium's
        #: TimeLimit would); None: at the scenario's end only.
        self.max_episode_steps = max_episode_steps
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._all = np.arange(num_envs)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Every env reset: ``seed`` an int (env i gets ``seed + i``), a
        sequence of one seed per env, or None; ``options`` as for
        :meth:`ExcavatorEnv.reset`, for every env, or with
        ``options["overrides"]`` a list of one overrides dict (or None) per
        env."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} envs")
        per_env = [options] * self.num_envs
        over = (options or {}).get("overrides")
        if isinstance(over, (list, tuple)) and over and all(o is None or isinstance(o, Mapping) for o in over):
            if len(over) != self.num_envs:
                raise ValueError(f"options['overrides']: {len(over)} entries for {self.num_envs} envs")
            per_env = [dict(options, overrides=o) for o in over]
        out = [e.reset(seed=s, options=o) for e, s, o in zip(self.envs, seeds, per_env)]
        self._autoreset[:] = False
        self._elapsed[:] = 0
        obs = np.stack([o for o, _ in out])
        return obs, self._infos([i for _, i in out])

    def _infos(self, infos: list[dict]) -> dict:
        keys = ("t_s", "tracking_error_deg", "pump_energy_j", "throttle_loss_j", "failure")
        out = {}
        for k in keys:
            vals = [i[k] for i in infos]
            out[k] = np.array(vals, dtype=object) if k == "failure" else np.array(vals)
            out["_" + k] = np.ones(len(infos), dtype=bool)
        return out

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        n, J = self.num_envs, len(self.joints)
        dim = self.single_observation_space.shape[0]
        a = np.asarray(actions, dtype=np.float64)
        if a.size != n * self.single_action_space.shape[0]:
            raise ValueError(f"actions: shape {a.shape}; allowed: {self.action_space.shape}")
        a = a.reshape(n, -1)
        every = not self._autoreset.any()
        if every:
            stepping, envs, cores, acts = self._all, self.envs, self._cores, a
        else:
            stepping = np.flatnonzero(~self._autoreset)
            envs = [self.envs[i] for i in stepping]
            cores = [e._core for e in envs]
            acts = a[stepping]
        for e in envs:
            if e._done:
                raise RuntimeError("ExcavatorVectorEnv.step: an episode is over: call reset()")
        if len(envs):
            status, ob, inf = _core.SimCore.env_step_many(cores, acts.ravel().tolist(), self.parallel)
            status = np.frombuffer(status, dtype=np.uint8)
            ob = np.frombuffer(ob, dtype="<f8").reshape(len(envs), dim)
            inf = np.frombuffer(inf, dtype="<f8").reshape(len(envs), 3 + J)
        if every:
            obs = ob.astype(self._dtype)
            info_all = inf.copy()
            failed = status == FAILED
            terminated = failed
            truncated = status == TRUNCATED
        else:
            obs = np.empty((n, dim), dtype=self._dtype)
            info_all = np.empty((n, 3 + J))
            terminated = np.zeros(n, dtype=bool)
            truncated = np.zeros(n, dtype=bool)
            resets = np.flatnonzero(self._autoreset)
            for i in resets:
                obs[i], info = self.envs[i].reset()
                self._elapsed[i] = 0
                info_all[i] = [info["t_s"], *info["tracking_error_deg"], info["pump_energy_j"], info["throttle_loss_j"]]
            if len(envs):
                obs[stepping] = ob
                info_all[stepping] = inf
                terminated[stepping] = status == FAILED
                truncated[stepping] = status == TRUNCATED
            failed = terminated[stepping]
        t_s = info_all[:, 0]
        err = info_all[:, 1 : 1 + J]
        pump = info_all[:, 1 + J]
        throttle = info_all[:, 2 + J]
        failure = np.full(n, None, dtype=object)
        if self._default_reward:
            rewards = -(1.0 * _sum_sq(err) + 0.1 * pump / 1e3)
        else:
            rewards = np.zeros(n)
        if not every:
            rewards[self._autoreset] = 0.0
        for k, (e, i) in enumerate(zip(envs, stepping)):
            e._episode["actions"].append(acts[k])
            if failed[k]:
                e._done = True
                failure[i] = e._core.failure
                rewards[i] = self.failure_reward
            elif not self._default_reward:
                info = {
                    "t_s": t_s[i],
                    "tracking_error_deg": err[i],
                    "pump_energy_j": pump[i],
                    "throttle_loss_j": throttle[i],
                    "action": acts[k],
                    "failure": None,
                }
                rewards[i] = float(e.reward_fn(info))
        for i in np.flatnonzero(truncated):
            self.envs[i]._done = True
        self._elapsed[stepping] += 1
        if self.max_episode_steps is not None:
            truncated |= ~terminated & (self._elapsed >= self.max_episode_steps) & ~self._autoreset
        self._autoreset = terminated | truncated
        ones = np.ones(n, dtype=bool)
        infos = {
            "t_s": t_s,
            "tracking_error_deg": err,
            "pump_energy_j": pump,
            "throttle_loss_j": throttle,
            "failure": failure,
            "_t_s": ones,
            "_tracking_error_deg": ones,
            "_pump_energy_j": ones,
            "_throttle_loss_j": ones,
            "_failure": ones,
        }
        return obs, rewards, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode != "rgb_array":
            return None
        return tuple(e.render() for e in self.envs)

    def metrics(self) -> list[dict]:
        """Each env's episode metrics so far."""
        return [e.metrics() for e in self.envs]

    def close_extras(self, **kwargs: Any) -> None:
        for e in self.envs:
            e.close()


def episode_steps(scenario: Any = None, overrides: Any = None) -> int:
    """A scenario's episode length in steps: duration / control period."""
    from . import load

    sc = load(scenario if scenario is not None else find_shipped("scenarios/flat-ground.toml"), overrides)
    return int(round(sc["duration"] / sc["sim"]["control_dt"]))


def make(scenario: Any = None, overrides: Any = None, **kwargs: Any) -> gymnasium.Env:
    """``gymnasium.make("imstwin/Excavator-v0", ...)`` with the scenario's
    own episode length as ``max_episode_steps`` (the registration's is the
    default flat ground's: 1200 steps)."""
    steps = episode_steps(scenario, overrides)
    return gymnasium.make(ENV_ID, max_episode_steps=steps, scenario=scenario, overrides=overrides, **kwargs)


def make_vec(num_envs: int, scenario: Any = None, overrides: Any = None, **kwargs: Any) -> ExcavatorVectorEnv:
    """:class:`ExcavatorVectorEnv`: ``num_envs`` envs stepped in Rust across
    threads (also ``gymnasium.make_vec("imstwin/Excavator-v0", num_envs,
    vectorization_mode="vector_entry_point")``)."""
    return ExcavatorVectorEnv(num_envs, scenario, overrides, **kwargs)


if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="imstwin.gym:ExcavatorEnv",
        vector_entry_point="imstwin.gym:ExcavatorVectorEnv",
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    )
