"""imstwin from Python: run and compare the excavator twin, with built-in
controllers or your own Python controller.

The step loop runs in Rust (the same code as the ``imstwin`` CLI); a Python
controller is called only at its control period (``sim.control_dt``, 10 ms
by default), once per actuated joint.

Units are SI throughout, pressures gauge [Pa]; valve commands are per port in
[-1, 1] (``u > 0`` meters in from supply, ``u < 0`` meters out to tank).

A Python controller is any object with::

    reset(joint: str, nominal: dict) -> None
    tick(joint: str, measurement: Measurement, reference: Reference) -> (u_a, u_b)

``reset`` is called once per joint before the run with the controller's own
nominal model of that joint (the keys of ``PlantNominal``: ``area_a_m2``,
``area_b_m2`` [m^2], ``stroke_m`` [m], ``kv_a``, ``kv_b`` [m^3/s/sqrt(Pa)],
``supply_pressure_pa``, ``tank_pressure_pa`` [Pa], ``mass_eq_kg`` [kg], ...,
plus ``dt_s``, the control period [s]). ``tick`` sees exactly what a
built-in controller sees: the sampled, held, delayed and noisy
:class:`Measurement` and the piston :class:`Reference`. An exception in
``reset`` or ``tick`` ends the run and is raised from :func:`run` with its
traceback (the MCAP, if any, is finished and its metrics marked
``failure``). ``tick`` may return ``(u_a, u_b, telemetry)`` with a dict of
telemetry (keys of :func:`telemetry_keys`, e.g. ``velocity_estimate_m_s``,
``funnel_upper_m``) that the MCAP's ``/control`` channel and the trace carry
as a built-in controller's.

:class:`Sim` is the step API for an outside agent (observations at each
control tick, one control period per ``step``); ``imstwin.gym`` has the
Gymnasium environment ``imstwin/Excavator-v0``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from . import _core
from ._core import Measurement, Reference

__all__ = [
    "run",
    "compare",
    "load",
    "controllers",
    "telemetry_keys",
    "find_shipped",
    "Measurement",
    "Reference",
    "Sim",
    "to_toml",
]
__version__ = _core.__version__


def controllers() -> list[str]:
    """The built-in controller names (``controller.kind`` values)."""
    return list(_core.controllers())


def telemetry_keys() -> list[str]:
    """The keys a Python controller's telemetry dict may have (the Rust
    ``Telemetry``'s fields, SI units in the names; missing keys are 0)."""
    return list(_core.telemetry_keys())


def find_shipped(rel: str) -> Path:
    """A shipped file (``scenarios/flat-ground.toml``, ``mjcf/scene.xml``)
    where the CLI looks for it: ``$IMSTWIN_HOME``, then the current folder
    (ValueError listing the places tried)."""
    return Path(_core.find_shipped(rel))


def _command_line() -> str:
    return " ".join(["python"] + sys.argv)


def _toml_value(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (str, os.PathLike)):
        return json.dumps(str(v))  # a TOML basic string is a JSON string
    if isinstance(v, Mapping):
        items = ", ".join(f"{_toml_key(k)} = {_toml_value(x, f'{where}.{k}')}" for k, x in v.items())
        return "{ " + items + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, f"{where}[{i}]") for i, x in enumerate(v)) + "]"
    raise ValueError(f"{where}: {type(v).__name__} {v!r} has no TOML form (use bool, int, float, str, list or dict)")


def _toml_key(k: Any) -> str:
    k = str(k)
    if k and all(c.isalnum() or c in "-_" for c in k):
        return k
    return json.dumps(k)


def to_toml(d: Mapping[str, Any]) -> str:
    """A scenario dict as TOML text (each top-level key a line; tables inline).

    The text is parsed by imstwin's own scenario parser, so errors, defaults
    and merges are exactly those of a scenario file."""
    if not isinstance(d, Mapping):
        raise ValueError(f"scenario: expected a path or a dict, got {type(d).__name__}")
    return "".join(f"{_toml_key(k)} = {_toml_value(v, str(k))}\n" for k, v in d.items())


def _overrides(overrides: Mapping[str, Any] | Sequence[str] | None) -> list[str]:
    """``{"a.b": v}`` (or CLI-style ``["a.b=v"]``) as ``--set`` arguments."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={_toml_value(v, str(k))}" for k, v in overrides.items()]
    if isinstance(overrides, (list, tuple)) and all(isinstance(s, str) for s in overrides):
        return list(overrides)
    raise ValueError("overrides: a dict {'key.path': value} or a list of 'key.path=value' strings")


def _scenario(scenario: Any) -> tuple[str | None, str | None, str]:
    if isinstance(scenario, (str, os.PathLike)):
        return os.fspath(scenario), None, Path(scenario).stem
    if isinstance(scenario, Mapping):
        return None, to_toml(scenario), "scenario"
    raise ValueError(f"scenario: expected a path or a dict, got {type(scenario).__name__}")


def _name(controller: Any) -> str:
    if isinstance(controller, str):
        return controller
    n = getattr(controller, "name", None)
    return n if isinstance(n, str) and n else type(controller).__name__.lower()


def load(
    scenario: str | os.PathLike | Mapping[str, Any],
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
) -> dict:
    """The scenario as a run sees it: every default merged, the overrides
    applied, validated (``ValueError`` with the CLI's message otherwise).
    Units are in the key names (``_m``, ``_pa``, ``_hz``...)."""
    path, text, name = _scenario(scenario)
    return json.loads(_core.scenario_json(path, text, name, _overrides(overrides)))


def run(
    scenario: str | os.PathLike | Mapping[str, Any],
    controller: Any = "c1",
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
    out: str | os.PathLike | None = None,
    trace: bool = False,
) -> dict:
    """Run one scenario to its end; return its metrics (the metrics JSON's contract).

    scenario: a scenario file, or a dict of its tables (``machine.mjcf``
        relative paths in a dict resolve against the CURRENT directory; in a
        file, against the file's folder, as in the CLI).
    controller: a built-in name (see :func:`controllers`) or a Python
        controller object (see the module doc); it is named by its ``name``
        attribute, else its class name in lower case.
    overrides: ``{"key.path": value}`` merged like the CLI's ``--set``
        (e.g. ``{"duration": 2.0, "seed": 3}``).
    out: where to write the run's MCAP (as ``imstwin run --out``).
    trace: also return the run's trace, decimated to 50 Hz: then the result
        is ``(metrics, trace)`` with ``trace = {"t_s": [s], "p_s_mpa": [MPa],
        "joints": {name: {"q_ref_deg", "q_deg" [deg], "error_mm" (piston
        position minus reference) [mm], "funnel_upper_mm", "funnel_lower_mm"
        [mm], "p_a_mpa", "p_b_mpa", "p_return_mpa" (NaN where none) [MPa]}}}``,
        numpy arrays when numpy is installed, else lists. The MCAP carries
        every step.

    Errors: bad arguments raise ValueError with the CLI's message; an
    exception in a Python controller is re-raised as it was; a numerical
    failure of the plant is not an error: the metrics carry ``failure``.
    """
    path, text, name = _scenario(scenario)
    cname = _name(controller)
    result = json.loads(
        _core.run_json(
            path,
            text,
            name,
            controller,
            cname,
            _overrides(overrides),
            None if out is None else os.fspath(out),
            _command_line(),
            bool(trace),
        )
    )
    if not trace:
        return result["metrics"]
    return result["metrics"], _arrays(result["trace"])


def _arrays(tr: dict) -> dict:
    """The trace's lists as numpy float arrays (lists without numpy); null -> NaN."""
    try:
        import numpy as np

        conv = lambda xs: np.array([np.nan if x is None else x for x in xs], dtype=float)  # noqa: E731
    except ImportError:
        conv = lambda xs: [float("nan") if x is None else x for x in xs]  # noqa: E731
    return {
        "t_s": conv(tr["t_s"]),
        "p_s_mpa": conv(tr["p_s_mpa"]),
        "joints": {j: {k: conv(v) for k, v in sig.items()} for j, sig in tr["joints"].items()},
    }


def compare(
    scenario: str | os.PathLike | Mapping[str, Any],
    controllers: Sequence[Any] = ("c1", "c2", "pid"),
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
    out_dir: str | os.PathLike | None = None,
) -> dict[str, dict]:
    """Run each controller (built-in names and Python objects alike) on the
    same scenario; return ``{name: metrics}``.

    With ``out_dir``: the files ``imstwin compare`` writes, by the same Rust
    functions: ``NAME.mcap`` per controller, ``metrics.json`` (rewritten
    after every run), ``table.md`` and the PNG plots (``tracking_JOINT.png``
    and the others of ``imstwin compare``).

    A numerical failure of one controller does not stop the comparison (its
    metrics carry ``failure``); an exception in a Python controller does:
    the files of the runs so far (the failed one included) are written,
    then the exception is raised.
    """
    path, text, name = _scenario(scenario)
    pairs = [(c, _name(c)) for c in controllers]
    got = json.loads(
        _core.compare_json(
            path,
            text,
            name,
            pairs,
            _overrides(overrides),
            None if out_dir is None else os.fspath(out_dir),
            _command_line(),
        )
    )
    return {n: got[n] for _, n in pairs if n in got}  # in the order given


from ._sim import Sim  # noqa: E402  (uses the helpers above)
