"""imstwin from Python: run and compare the excavator twin with built-in or
Python controllers. SI units, pressures gauge [Pa], valve commands per port
in [-1, 1]."""

import os
from typing import Any, Callable, Mapping, Protocol, Sequence

from pathlib import Path

from ._core import Measurement as Measurement, Reference as Reference
from ._sim import Sim as Sim

__version__: str

Scenario = str | os.PathLike[str] | Mapping[str, Any]
Overrides = Mapping[str, Any] | Sequence[str] | None

class Controller(Protocol):
    """A Python controller, one object for all joints."""

    def reset(self, joint: str, nominal: dict[str, float]) -> None:
        """Before the run, per joint: the controller's nominal model
        (PlantNominal's keys, SI, plus `dt_s`, the control period [s])."""
    def tick(
        self, joint: str, measurement: Measurement, reference: Reference
    ) -> tuple[float, float] | tuple[float, float, dict[str, float | int]]:
        """Per joint and control period: the port commands (u_a, u_b), each
        in [-1, 1], optionally with a telemetry dict (keys of
        telemetry_keys(); it lands in the MCAP's /control channel)."""

def controllers() -> list[str]:
    """The built-in controller names."""

def telemetry_keys() -> list[str]:
    """The keys a Python controller's telemetry dict may have (SI units in the names)."""

def find_shipped(rel: str) -> Path:
    """A shipped file ($IMSTWIN_HOME, the current folder, beside the
    executable, as the CLI finds it), else the package's own copy."""

def data_dir() -> Path:
    """The package's shipped files: scenarios/ and mjcf/."""

def scenarios() -> list[str]:
    """The shipped scenarios' names ("flat-ground", "heldout/minimal", ...)."""

def export(mcap: str | os.PathLike[str], out_dir: str | os.PathLike[str], format: str = "parquet") -> list[Path]:
    """imstwin export without the CLI; the files written."""

def read_mcap(mcap: str | os.PathLike[str]) -> dict[str, Any]:
    """{table: pandas.DataFrame}: the export's tables in memory (attrs: units, source, metadata)."""

Progress = Callable[[str, float, float], None]

class ProgressBar:
    """A text progress bar (stderr); a progress callable."""

    def __init__(self, stream: Any = None, width: int = 30) -> None: ...
    def __call__(self, controller: str, t_s: float, duration_s: float) -> None: ...

def to_toml(d: Mapping[str, Any]) -> str:
    """A scenario dict as TOML text."""

def load(scenario: Scenario, overrides: Overrides = None) -> dict[str, Any]:
    """The resolved scenario (defaults merged, overrides applied, validated)."""

def run(
    scenario: Scenario,
    controller: str | Controller = "c1",
    overrides: Overrides = None,
    out: str | os.PathLike[str] | None = None,
    trace: bool = False,
    progress: bool | Progress | None = None,
) -> dict[str, Any] | tuple[dict[str, Any], dict[str, Any]]:
    """One run; its metrics (the metrics JSON's contract), or with
    trace=True (metrics, trace): the 50 Hz trace as numpy arrays (t_s [s],
    p_s_mpa [MPa], joints.NAME.{q_ref_deg, q_deg [deg], error_mm,
    funnel_upper_mm, funnel_lower_mm [mm], p_a_mpa, p_b_mpa, p_return_mpa
    [MPa]}). A dict scenario's relative `machine.mjcf` resolves against the
    current directory."""

def compare(
    scenario: Scenario,
    controllers: Sequence[str | Controller] = ("c1", "c2", "pid"),
    overrides: Overrides = None,
    out_dir: str | os.PathLike[str] | None = None,
    progress: bool | Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """Each controller on the same scenario: {name: metrics}; with out_dir,
    the CLI compare's files: NAME.mcap, metrics.json, table.md and the PNG
    plots. A Python controller's exception stops it (files written, then
    raised)."""
