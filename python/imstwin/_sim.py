"""imstwin.Sim: the step API of an outside agent (a policy, a Python
controller that wants the loop, a Monte-Carlo study).

Each ``step`` advances exactly one control period (``sim.control_dt``):
the twin runs its physics steps in Rust, stops at the next control tick
right after the sensors are sampled, and hands them back; the commands of
the next ``step`` are applied at that tick and held for the period, as a
built-in controller's are. The observation is exactly what a built-in
controller sees at its tick (the sensor model: sampling, hold, latency,
noise, quantisation); the true state is in ``info["privileged"]``, flagged
so because no real controller can measure it.
"""

from __future__ import annotations

import json
import os
from typing import Any, Mapping, Sequence

from . import _core
from ._core import Measurement, Reference

RUNNING, TRUNCATED, FAILED = 0, 1, 2
_OBS = list(_core.SimCore.obs_fields())
_TRUTH_GLOBAL, _TRUTH_JOINT = (list(x) for x in _core.SimCore.truth_fields())


class Sim:
    """One scenario under an outside agent, an episode per :meth:`reset`.

    scenario, overrides: as for :func:`imstwin.run` (bad input raises
        ValueError with the CLI's message).
    agent: the agent's name in the metrics and the MCAP.
    out: an MCAP per episode (``{episode}`` in the path numbers them
        1, 2, ...; without it each episode overwrites the file). The file is
        finished when the episode ends (truncated or failed), at the next
        ``reset`` or at :meth:`close` (then marked interrupted).
    """

    def __init__(
        self,
        scenario: str | os.PathLike | Mapping[str, Any],
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        agent: str = "agent",
        out: str | os.PathLike | None = None,
    ):
        from . import _command_line, _fit_snapshots, _overrides, _scenario

        path, text, name = _scenario(scenario)
        sets = _fit_snapshots(path, text, name, _overrides(overrides))
        self._source = (path, text, name, sets)
        self._core = _core.SimCore(
            path,
            text,
            name,
            sets,
            agent,
            None if out is None else os.fspath(out),
            _command_line(),
        )
        #: The actuated joints, in the order of commands and observations.
        self.joints: tuple[str, ...] = tuple(self._core.joints)
        #: The control period [s] (one ``step``).
        self.control_dt_s: float = self._core.control_dt_s
        #: The physics step [s].
        self.physics_dt_s: float = self._core.physics_dt_s
        #: The scenario's duration [s]: the episode ends (truncated) there.
        self.duration_s: float = self._core.duration_s
        self._status = FAILED
        self._tick = 0

    # -- the loop ---------------------------------------------------------

    def reset(
        self, seed: int | None = None, overrides: Mapping[str, Any] | Sequence[str] | None = None
    ) -> tuple[dict, dict]:
        """A new episode; ``seed`` is the sensor-noise seed (the scenario's
        ``seed``; None keeps the scenario's). ``overrides`` (as for
        :func:`imstwin.run`) apply to this episode only, on top of the
        Sim's own: a payload, an as-built machine (``machine.build =
        "as-built"`` or ``"datasheet"``; the as-built draw follows the seed), sensor noise, ...; the MJCF
        stays the Sim's. Returns ``(obs, info)`` at the first control tick
        (t = 0)."""
        return self._out(self._reset_raw(seed, overrides))

    def _reset_raw(self, seed: int | None, overrides: Any, env: bool = False) -> tuple:
        """:meth:`reset`'s (status, raw observation, raw privileged state);
        with ``env``, the Gymnasium env's (status, observation and info
        bytes)."""
        from . import _fit_snapshots, _overrides

        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0 or seed >= 2**64):
            raise ValueError(f"seed {seed!r}: allowed: an integer in [0, 2^64)")
        extra = _overrides(overrides)
        if extra:
            path, text, name, base = self._source
            extra = _fit_snapshots(path, text, name, base + extra)[len(base) :]
        self._tick = 0
        out = (self._core.env_reset if env else self._core.reset)(seed, extra or None)
        self._status = out[0]
        self.duration_s = self._core.duration_s
        self.control_dt_s = self._core.control_dt_s
        self.physics_dt_s = self._core.physics_dt_s
        return out

    def step(self, commands: Any, telemetry: Any = None) -> tuple[dict, dict]:
        """Apply ``commands`` at the current tick, hold them one control
        period, return ``(obs, info)`` at the next tick.

        commands: the port-valve commands ``(u_a, u_b)`` per joint, each in
            [-1, 1] (u > 0 meters in from supply, u < 0 meters out to tank;
            clamped, a non-finite one becomes 0, as for every controller):
            ``{joint: (u_a, u_b)}``, a sequence of pairs in :attr:`joints`
            order, or a flat sequence / array ``[u_a0, u_b0, u_a1, ...]``.
        telemetry: optional, ``{joint: dict}`` or a sequence (dict or None
            per joint) of telemetry for the MCAP (see
            :func:`imstwin.telemetry_keys`).

        ``info["truncated"]`` is True at the scenario's end (the obs is the
        sensors at t = duration), ``info["failure"]`` the message of a
        numerical failure that ended the episode; stepping on after either
        raises RuntimeError.
        """
        tel = None
        if telemetry is not None:
            if isinstance(telemetry, Mapping):
                unknown = set(telemetry) - set(self.joints)
                if unknown:
                    raise ValueError(f"telemetry: unknown joint(s) {sorted(unknown)}; allowed: {', '.join(self.joints)}")
                tel = [telemetry.get(j) for j in self.joints]
            else:
                tel = list(telemetry)
        out = self._core.step(self._flat(commands), tel)
        self._tick += 1
        return self._out(out)

    def _flat(self, commands: Any) -> list[float]:
        n = len(self.joints)
        if isinstance(commands, Mapping):
            missing = [j for j in self.joints if j not in commands]
            unknown = sorted(set(commands) - set(self.joints))
            if missing or unknown:
                raise ValueError(
                    f"commands: give (u_a, u_b) for each of {', '.join(self.joints)}"
                    + (f"; missing {', '.join(missing)}" if missing else "")
                    + (f"; unknown {', '.join(map(str, unknown))}" if unknown else "")
                )
            commands = [commands[j] for j in self.joints]
        if hasattr(commands, "tolist"):  # numpy
            commands = commands.tolist()
        try:
            items = list(commands)
            if all(isinstance(p, (list, tuple)) for p in items):
                return [float(x) for p in items for x in p]
            return [float(x) for x in items]
        except (TypeError, ValueError):
            raise ValueError(
                f"commands: (u_a, u_b) per joint ({', '.join(self.joints)}), a flat list of {2 * n} floats, "
                f"or a dict {{joint: (u_a, u_b)}}; got {commands!r}"
            ) from None

    def _out(self, out: tuple[int, list[float], list[float]]) -> tuple[dict, dict]:
        status, obs, truth = out
        self._status = status
        k = len(_OBS)
        meas, refs = {}, {}
        for i, j in enumerate(self.joints):
            o = obs[i * k : (i + 1) * k]
            meas[j] = Measurement(o[0], o[1], o[2], o[3], o[4])
            refs[j] = Reference(o[5], o[6], o[7])
        g = len(_TRUTH_GLOBAL)
        kj = len(_TRUTH_JOINT)
        priv = dict(zip(_TRUTH_GLOBAL, truth[:g]))
        priv["joints"] = {
            j: dict(zip(_TRUTH_JOINT, truth[g + i * kj : g + (i + 1) * kj])) for i, j in enumerate(self.joints)
        }
        t = priv["t_s"]
        observation = {"t_s": t, "measurements": meas, "references": refs}
        info = {
            "t_s": t,
            "tick": self._tick,
            "truncated": status == TRUNCATED,
            "failure": self._core.failure if status == FAILED else None,
            "privileged": priv,
        }
        return observation, info

    # -- around the loop --------------------------------------------------

    @property
    def done(self) -> bool:
        """The episode ended (truncated at the scenario's end or failed)."""
        return self._status != RUNNING

    @property
    def seed(self) -> int:
        """The current episode's sensor-noise seed."""
        return self._core.seed

    def nominal(self) -> dict[str, dict]:
        """The controller's nominal model per joint, as a Python
        controller's ``reset`` gets it (``PlantNominal``'s keys, SI, plus
        ``dt_s``); after :meth:`reset`."""
        return dict(zip(self.joints, self._core.nominal()))

    def render(self) -> Any:
        """A picture of the twin now: the OSMesa renderer of the scenario's
        snapshots (its camera, ``snapshots.width`` x ``snapshots.height``,
        the cylinders and the scene's overlay), as a ``(height, width, 3)``
        uint8 numpy array, rows top-down. After :meth:`reset`."""
        import numpy as np

        w, h, rgb = self._core.render()
        return np.frombuffer(rgb, dtype=np.uint8).reshape(h, w, 3)

    def metrics(self) -> dict:
        """The episode's metrics so far (the metrics JSON's contract; for a
        whole episode they equal :func:`imstwin.run`'s for the same
        commands)."""
        return json.loads(self._core.metrics_json())

    def close(self) -> None:
        """Finish the episode's MCAP (if any)."""
        self._core.close()

    def __enter__(self) -> "Sim":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
