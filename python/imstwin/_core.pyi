"""The compiled part of imstwin (pyo3). Use the functions of `imstwin`."""

from typing import Any

__version__: str

class Measurement:
    """What the sensors give a controller at a control tick: sampled, held,
    delayed and noisy exactly as a built-in controller sees it."""

    def __init__(self, t: float, position_m: float, p_a_pa: float, p_b_pa: float, p_s_pa: float) -> None: ...

    @property
    def t(self) -> float:
        """Time of the tick [s]."""
    @property
    def position_m(self) -> float:
        """Piston position x_p in [0, stroke] [m]."""
    @property
    def p_a_pa(self) -> float:
        """Chamber A (cap side) pressure, gauge [Pa]."""
    @property
    def p_b_pa(self) -> float:
        """Chamber B (rod side) pressure, gauge [Pa]."""
    @property
    def p_s_pa(self) -> float:
        """Supply pressure, gauge [Pa]."""

class Reference:
    """The reference of one joint in piston coordinates at a control tick."""

    def __init__(self, position_m: float, velocity_m_s: float, accel_m_s2: float) -> None: ...

    @property
    def position_m(self) -> float:
        """Piston position [m]."""
    @property
    def velocity_m_s(self) -> float:
        """Piston velocity [m/s]."""
    @property
    def accel_m_s2(self) -> float:
        """Piston acceleration [m/s^2]."""

def run_json(
    path: str | None,
    text: str | None,
    name: str,
    controller: Any,
    controller_name: str,
    overrides: list[str],
    out: str | None,
    command_line: str,
    trace: bool = False,
    progress: Any = None,
) -> str:
    """One run; {"metrics": ..., "trace": ...} as JSON text; progress(controller, t_s, duration_s)."""

def scenario_json(path: str | None, text: str | None, name: str, overrides: list[str]) -> str:
    """The resolved scenario as JSON text."""

def controllers() -> list[str]:
    """The built-in controller names."""

def table_markdown(metrics_json: str) -> str:
    """compare's table.md from {controller: metrics} JSON."""

def compare_json(
    path: str | None,
    text: str | None,
    name: str,
    controllers: list[tuple[Any, str]],
    overrides: list[str],
    out_dir: str | None,
    command_line: str,
    progress: Any = None,
) -> str:
    """compare: {name: metrics} as JSON text; with out_dir the CLI compare's files."""

def export_files(mcap: str, format: str, out_dir: str) -> list[str]:
    """imstwin export MCAP --format FORMAT --out OUT_DIR; the files written."""

def mcap_tables(mcap: str) -> tuple[dict[str, str], dict[str, dict[str, Any]]]:
    """(metadata, {table: {"columns": [(name, dtype, values)], "units", "source"}})."""

def telemetry_keys() -> list[str]:
    """The telemetry keys a Python controller may report."""

def find_shipped(rel: str) -> str:
    """A shipped file as the CLI finds it."""

class SimCore:
    """One scenario under an outside agent (use imstwin.Sim)."""

    def __init__(
        self,
        path: str | None,
        text: str | None,
        name: str,
        overrides: list[str],
        agent: str,
        out: str | None,
        command_line: str,
    ) -> None: ...
    def reset(
        self, seed: int | None = None, overrides: list[str] | None = None
    ) -> tuple[int, list[float], list[float]]:
        """(status 0 running / 1 truncated / 2 failed, observation, privileged state)."""
    def render(self) -> tuple[int, int, bytes]:
        """(width, height, RGB rows top-down) of the twin now."""
    def bounds(self) -> dict[str, Any]:
        """stroke_m per joint, overrun_m, pressure_min_pa, pressure_max_pa, sensors."""
    @staticmethod
    def step_many(
        sims: list["SimCore"], commands: list[float], parallel: bool = True
    ) -> tuple[bytes, list[float], list[float]]:
        """One control period of each Sim (commands flat, Sim after Sim), the
        physics on rayon's threads: (statuses, observations, privileged states), flat."""
    def step(
        self, commands: list[float], telemetry: list[dict[str, float | int] | None] | None = None
    ) -> tuple[int, list[float], list[float]]:
        """One control period with [u_a, u_b] per joint, flat."""
    def metrics_json(self) -> str: ...
    def close(self) -> None: ...
    def nominal(self) -> list[dict[str, float]]: ...
    @staticmethod
    def obs_fields() -> list[str]: ...
    @staticmethod
    def truth_fields() -> tuple[list[str], list[str]]: ...
    @property
    def joints(self) -> list[str]: ...
    @property
    def control_dt_s(self) -> float: ...
    @property
    def physics_dt_s(self) -> float: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def steps(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def failure(self) -> str | None: ...
    @property
    def scenario_path(self) -> str: ...
