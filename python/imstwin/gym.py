"""The Gymnasium environment of the twin: ``imstwin/Excavator-v0``.

    import gymnasium, imstwin.gym
    env = gymnasium.make("imstwin/Excavator-v0", scenario="scenarios/flat-ground.toml")
    # or, without importing first: gymnasium.make("imstwin.gym:imstwin/Excavator-v0", ...)

One ``step`` is one control period of the scenario (``sim.control_dt``,
10 ms in the shipped scenarios): the action is applied at the control tick
and held, as a built-in controller's commands are. See docs/python.md for
the spaces (units), the reward and the episode's end.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Mapping, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _core
from ._sim import FAILED, TRUNCATED, Sim

ENV_ID = "imstwin/Excavator-v0"

#: Per joint in the observation, in this order (then the globals).
OBS_JOINT = (
    "position_m",  # measured piston position [m] (sensor model)
    "ref_position_m",  # piston reference [m]
    "error_mm",  # ref_position - position [mm] (measured)
    "ref_velocity_m_s",  # piston reference velocity [m/s]
    "ref_accel_m_s2",  # piston reference acceleration [m/s^2]
    "p_a_mpa",  # measured chamber A pressure, gauge [MPa]
    "p_b_mpa",  # measured chamber B pressure, gauge [MPa]
)
#: After the joints: the measured supply pressure (the first joint's
#: sensor) [MPa] and the episode's progress t / duration [-].
OBS_GLOBAL = ("p_s_mpa", "progress")

_FIELDS = list(_core.SimCore.obs_fields())
_TG, _TJ = (list(x) for x in _core.SimCore.truth_fields())


def tracking_energy_reward(info: Mapping[str, Any], w_track_per_deg2: float = 1.0, w_energy_per_kj: float = 0.1) -> float:
    """The default reward of one control period:

        r = -(w_track * sum_j e_j^2 + w_energy * E_pump)

    e_j: the TRUE tracking error of joint j at the end of the period,
    q_j - q_ref_j [deg]; E_pump: the pump's energy over the period [kJ]
    (the hydraulic ledger). w_track = 1 /deg^2, w_energy = 0.1 /kJ: on
    flat ground C1 (errors ~0.1 deg, pump ~10-30 kW) scores both terms
    at a similar size."""
    e = info["tracking_error_deg"]
    return -(w_track_per_deg2 * float(np.dot(e, e)) + w_energy_per_kj * info["pump_energy_j"] / 1e3)


class ExcavatorEnv(gymnasium.Env):
    """The twin's excavator front as a Gymnasium environment.

    scenario: a scenario file or dict (default: the shipped
        ``scenarios/flat-ground.toml`` found as the CLI finds it,
        ``$IMSTWIN_HOME`` or the current folder); overrides as for
        :func:`imstwin.run`.
    reward: ``f(info) -> float`` replacing :func:`tracking_energy_reward`
        (``info`` is the step's info dict: ``tracking_error_deg``,
        ``pump_energy_j``, ``throttle_loss_j``, ``action``, ...).
    failure_reward: the reward of the step on which a numerical failure
        terminates the episode.
    dtype: of both spaces (float32 by default; float64 keeps every digit).
    privileged_info: also put the whole true state in ``info["privileged"]``
        (costs ~10 us a step).
    out: an MCAP per episode (``{episode}`` numbers them).
    """

    metadata = {"render_modes": []}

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
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: allowed: None (use out= for an MCAP per episode)")
        if scenario is None:
            scenario = _core.find_shipped("scenarios/flat-ground.toml")
        self.sim = Sim(scenario, overrides, agent="gym", out=out)
        self._core = self.sim._core
        self.joints = self.sim.joints
        n = len(self.joints)
        self.reward_fn = reward or tracking_energy_reward
        self.failure_reward = float(failure_reward)
        self.privileged_info = privileged_info
        self._dtype = np.dtype(dtype)
        #: Action: [u_a, u_b] per joint in :attr:`joints` order, each in [-1, 1].
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=self._dtype)
        dim = n * len(OBS_JOINT) + len(OBS_GLOBAL)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=self._dtype)
        #: Names of the observation's entries ("boom.position_m", ..., "progress").
        self.observation_names = [f"{j}.{f}" for j in self.joints for f in OBS_JOINT] + list(OBS_GLOBAL)
        # The observation is one matrix product of the Sim's raw vector.
        k = len(_FIELDS)
        col = {f: i for i, f in enumerate(_FIELDS)}
        m = np.zeros((dim, n * k))
        for i in range(n):
            r = i * len(OBS_JOINT)
            c = i * k
            m[r + 0, c + col["position_m"]] = 1.0
            m[r + 1, c + col["ref_position_m"]] = 1.0
            m[r + 2, c + col["ref_position_m"]] = 1e3
            m[r + 2, c + col["position_m"]] = -1e3
            m[r + 3, c + col["ref_velocity_m_s"]] = 1.0
            m[r + 4, c + col["ref_accel_m_s2"]] = 1.0
            m[r + 5, c + col["p_a_pa"]] = 1e-6
            m[r + 6, c + col["p_b_pa"]] = 1e-6
        m[n * len(OBS_JOINT), col["p_s_pa"]] = 1e-6
        m[n * len(OBS_JOINT) + 1, col["t"]] = 1.0 / self.sim.duration_s
        self._obs_matrix = m
        g, kj = len(_TG), len(_TJ)
        self._q = [g + i * kj + _TJ.index("q_rad") for i in range(n)]
        self._q_ref = [g + i * kj + _TJ.index("q_ref_rad") for i in range(n)]
        self._pump = _TG.index("pump_energy_j")
        self._throttle = _TG.index("throttle_loss_j")
        self._last = None
        self._done = True

    def _observe(self, obs: list[float]) -> np.ndarray:
        return (self._obs_matrix @ np.asarray(obs)).astype(self._dtype)

    def _info(self, status: int, truth: list[float], action: np.ndarray | None) -> dict:
        t = np.asarray(truth)
        last = self._last if self._last is not None else t
        info = {
            "t_s": truth[0],
            "tracking_error_deg": np.degrees(t[self._q] - t[self._q_ref]),
            "pump_energy_j": truth[self._pump] - last[self._pump],
            "throttle_loss_j": truth[self._throttle] - last[self._throttle],
            "action": action,
            "failure": self._core.failure if status == FAILED else None,
        }
        if self.privileged_info:
            info["privileged"] = {
                **dict(zip(_TG, truth[: len(_TG)])),
                "joints": {
                    j: dict(zip(_TJ, truth[len(_TG) + i * len(_TJ) : len(_TG) + (i + 1) * len(_TJ)]))
                    for i, j in enumerate(self.joints)
                },
            }
        self._last = t
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """A new episode. ``seed`` is the twin's sensor-noise seed itself
        (``reset(seed=7)`` is the scenario run with ``seed = 7``) and seeds
        the env's ``np_random``; without a seed the next episode's noise seed
        is drawn from ``np_random``."""
        super().reset(seed=seed)
        twin_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        self._last = None
        status, obs, truth = self._core.reset(twin_seed)
        self._done = status != 0
        return self._observe(obs), self._info(status, truth, None)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if self._done:
            raise RuntimeError("ExcavatorEnv.step: the episode is over: call reset()")
        if a.shape[0] != self.action_space.shape[0]:
            raise ValueError(
                f"action: {a.shape[0]} numbers; allowed: {self.action_space.shape[0]} ([u_a, u_b] per joint {', '.join(self.joints)}, in [-1, 1])"
            )
        status, obs, truth = self._core.step(a.tolist())
        info = self._info(status, truth, a)
        terminated = status == FAILED
        truncated = status == TRUNCATED
        self._done = terminated or truncated
        reward = self.failure_reward if terminated else float(self.reward_fn(info))
        return self._observe(obs), reward, terminated, truncated, info

    def metrics(self) -> dict:
        """The episode's metrics so far (the metrics JSON's contract)."""
        return self.sim.metrics()

    def close(self) -> None:
        self.sim.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="imstwin.gym:ExcavatorEnv")
