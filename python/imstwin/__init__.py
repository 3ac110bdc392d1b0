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
    "scenarios",
    "data_dir",
    "export",
    "read_mcap",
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


def data_dir() -> Path:
    """The folder of the files the package ships: ``scenarios/`` (with the
    files they include) and ``mjcf/``, inside the installed package."""
    return Path(__file__).resolve().parent / "data"


def find_shipped(rel: str) -> Path:
    """A shipped file (``scenarios/flat-ground.toml``, ``mjcf/scene.xml``)
    where the CLI looks for it (``$IMSTWIN_HOME``, then the current folder,
    then beside the executable), else the package's own copy
    (:func:`data_dir`); ValueError listing the places tried."""
    try:
        return Path(_core.find_shipped(rel))
    except ValueError as e:
        own = data_dir() / rel
        if own.is_file():
            return own
        raise ValueError(f"{e}; nor in the package's data ({data_dir()})") from None


def scenarios() -> list[str]:
    """The shipped scenarios' names (``flat-ground``, ``dig-cycle``, ...,
    ``heldout/minimal``, ``paper/flat-ground``), each accepted wherever a
    scenario is (``run("flat-ground")``). Those of the package's data: a
    ``.toml`` under ``scenarios/`` that is a scenario (it loads), so the
    fragments it includes and the calibration's fit files are not."""
    root = data_dir() / "scenarios"
    names = []
    for f in sorted(root.rglob("*.toml")):
        try:
            _core.scenario_json(os.fspath(f), None, f.stem, ["snapshots.times=[]"])
        except ValueError:
            continue
        names.append(f.relative_to(root).with_suffix("").as_posix())
    return names


def _shipped_scenario(name: str) -> Path | None:
    """A shipped scenario's file by its name (``flat-ground``,
    ``heldout/minimal``, with or without ``.toml``), None if none."""
    rel = name if name.endswith(".toml") else name + ".toml"
    if os.path.isabs(rel) or ".." in Path(rel).parts:
        return None
    try:
        return find_shipped(f"scenarios/{rel}")
    except ValueError:
        return None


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
        path = os.fspath(scenario)
        if not os.path.exists(path) and isinstance(scenario, str):
            # A shipped scenario's name: "flat-ground", "heldout/minimal".
            shipped = _shipped_scenario(scenario)
            if shipped is not None:
                path = os.fspath(shipped)
        return path, None, Path(path).stem
    if isinstance(scenario, Mapping):
        return None, to_toml(scenario), "scenario"
    raise ValueError(f"scenario: expected a path or a dict, got {type(scenario).__name__}")


def _fit_snapshots(path: str | None, text: str | None, name: str, sets: list[str], stacklevel: int = 3) -> list[str]:
    """Overrides that shorten the run (``duration``) drop the scenario's
    snapshots past its new end, with a warning, instead of failing on
    ``snapshots.times``; snapshots set by the overrides themselves are
    checked as given."""
    if not sets or any(a.split("=", 1)[0].strip().startswith("snapshots") for a in sets):
        return sets
    try:
        _core.scenario_json(path, text, name, sets)
        return sets
    except ValueError as e:
        if "snapshots.times[" not in str(e):
            raise
        first = e
    try:
        times = json.loads(_core.scenario_json(path, text, name, []))["snapshots"]["times"]
        duration = json.loads(_core.scenario_json(path, text, name, sets + ["snapshots.times=[]"]))["duration"]
    except ValueError:
        raise first from None
    kept = [t for t in times if 0.0 <= t <= duration]
    dropped = [t for t in times if t not in kept]
    if not dropped:
        raise first
    import warnings

    warnings.warn(
        f"{name}: the overrides end the run at {duration} s: its snapshots at {', '.join(f'{t} s' for t in dropped)} are dropped",
        UserWarning,
        stacklevel=stacklevel,
    )
    return sets + [f"snapshots.times={_toml_value(kept, 'snapshots.times')}"]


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
    sets = _fit_snapshots(path, text, name, _overrides(overrides))
    return json.loads(_core.scenario_json(path, text, name, sets))


def run(
    scenario: str | os.PathLike | Mapping[str, Any],
    controller: Any = "c1",
    overrides: Mapping[str, Any] | Sequence[str] | None = None,
    out: str | os.PathLike | None = None,
    trace: bool = False,
    progress: Any = None,
) -> dict:
    """Run one scenario to its end; return its metrics (the metrics JSON's contract).

    scenario: a scenario file, a shipped scenario's name (``"flat-ground"``,
        see :func:`scenarios`), or a dict of its tables (``machine.mjcf``
        relative paths in a dict resolve against the CURRENT directory; in a
        file, against the file's folder, as in the CLI).
    controller: a built-in name (see :func:`controllers`) or a Python
        controller object (see the module doc); it is named by its ``name``
        attribute, else its class name in lower case.
    overrides: ``{"key.path": value}`` merged like the CLI's ``--set``
        (e.g. ``{"duration": 2.0, "seed": 3}``); a ``duration`` that ends
        the run before some of the scenario's snapshots drops those, with a
        warning.
    out: where to write the run's MCAP (as ``imstwin run --out``).
    progress: ``True`` for a progress bar on stderr, or a callable
        ``progress(controller, t_s, duration_s)``, called from the run about
        every 1 % of the simulated time and once at its end (an exception in
        it ends the run, as one in a Python controller does).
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
    sets = _fit_snapshots(path, text, name, _overrides(overrides))
    result = json.loads(
        _core.run_json(
            path,
            text,
            name,
            controller,
            cname,
            sets,
            None if out is None else os.fspath(out),
            _command_line(),
            bool(trace),
            _progress(progress),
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
    progress: Any = None,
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

    progress: as for :func:`run`, per controller in turn (the callable gets
    the controller's name).
    """
    path, text, name = _scenario(scenario)
    pairs = [(c, _name(c)) for c in controllers]
    sets = _fit_snapshots(path, text, name, _overrides(overrides))
    got = json.loads(
        _core.compare_json(
            path,
            text,
            name,
            pairs,
            sets,
            None if out_dir is None else os.fspath(out_dir),
            _command_line(),
            _progress(progress),
        )
    )
    return {n: got[n] for _, n in pairs if n in got}  # in the order given


class ProgressBar:
    """A text progress bar on a stream (stderr by default), one line per
    controller: ``c1  [##########..........]  50 %  6.0/12.0 s simulated``.
    An instance is a ``progress`` callable for :func:`run` and
    :func:`compare`."""

    def __init__(self, stream: Any = None, width: int = 30):
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._last: tuple[str, int] | None = None

    def __call__(self, controller: str, t_s: float, duration_s: float) -> None:
        frac = 1.0 if duration_s <= 0 else min(max(t_s / duration_s, 0.0), 1.0)
        pct = int(100 * frac)
        if self._last == (controller, pct):
            return
        if self._last is not None and self._last[0] != controller:
            self.stream.write("\n")
        self._last = (controller, pct)
        done = int(self.width * frac)
        self.stream.write(
            f"\r{controller}  [{'#' * done}{'.' * (self.width - done)}] {pct:3d} %  {t_s:.1f}/{duration_s:.1f} s simulated"
        )
        if frac >= 1.0:
            self.stream.write("\n")
            self._last = None
        self.stream.flush()


def _progress(progress: Any) -> Any:
    if progress is None or progress is False:
        return None
    if progress is True:
        return ProgressBar()
    if not callable(progress):
        raise ValueError(f"progress: True, None or a callable progress(controller, t_s, duration_s); got {progress!r}")
    return progress


def export(mcap: str | os.PathLike, out_dir: str | os.PathLike, format: str = "parquet") -> list[Path]:
    """``imstwin export MCAP --format FORMAT --out OUT_DIR`` without the CLI:
    the library's own export (one table per channel, the joined 100 Hz
    ``signals``; unit-suffixed columns, values bit for bit the MCAP's,
    Parquet metadata). ``format``: ``"parquet"`` or ``"csv"``. Returns the
    files written."""
    return [Path(p) for p in _core.export_files(os.fspath(mcap), format, os.fspath(out_dir))]


def read_mcap(mcap: str | os.PathLike) -> dict:
    """A run's MCAP as pandas DataFrames, ``{table: DataFrame}``, the
    tables ``imstwin export`` writes (same names, columns, types and
    values: the library's export, read in memory, no files). Integers are
    pandas ``Int64``, booleans ``boolean`` (both nullable), floats
    ``float64`` (null as NaN), text ``object``. Each frame's ``attrs`` has
    ``units`` (column -> unit), ``source`` (channel, schema, encoding) and
    ``metadata`` (the MCAP's ``imstwin`` record: scenario, its SHA-256,
    seed, controller, version, command line). Needs pandas."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("imstwin.read_mcap needs pandas (pip install pandas)") from None
    meta, tables = _core.mcap_tables(os.fspath(mcap))
    dtypes = {"int64": "Int64", "float64": "float64", "bool": "boolean", "str": object}
    frames = {}
    for name, t in tables.items():
        df = pd.DataFrame({c: pd.array(v, dtype=dtypes[d]) if d != "float64" else pd.Series(v, dtype="float64").to_numpy() for c, d, v in t["columns"]})
        df.attrs["units"] = dict(t["units"])
        df.attrs["source"] = dict(t["source"])
        df.attrs["metadata"] = dict(meta)
        frames[name] = df
    return frames


from ._sim import Sim  # noqa: E402  (uses the helpers above)
