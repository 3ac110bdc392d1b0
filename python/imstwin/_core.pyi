"""The compiled part of imstwin (pyo3). Use the functions of `imstwin`."""

from typing import Any

__version__: str

class Measurement:
    """What the sensors give a controller at a control tick: sampled, held,
    delayed and noisy exactly as a built-in controller sees it."""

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
) -> str:
    """One run; {"metrics": ..., "trace": ...} as JSON text."""

def scenario_json(path: str | None, text: str | None, name: str, overrides: list[str]) -> str:
    """The resolved scenario as JSON text."""

def controllers() -> list[str]:
    """The built-in controller names."""

def table_markdown(metrics_json: str) -> str:
    """compare's table.md from {controller: metrics} JSON."""
