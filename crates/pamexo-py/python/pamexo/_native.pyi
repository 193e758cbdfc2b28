"""Type stubs of the Rust extension (pamexo._native)."""

from os import PathLike
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

__version__: str

class Scenario:
    """A scenario: its TOML text (comments kept) and its compiled, checked form."""

    @staticmethod
    def preset(name: str) -> "Scenario": ...
    @staticmethod
    def from_toml(text: str, origin: str = "<string>") -> "Scenario": ...
    @staticmethod
    def load(path: Union[str, PathLike]) -> "Scenario": ...
    def set(self, key: str, value: Any) -> None: ...
    def set_many(self, values: Any) -> None: ...
    def with_patient(self, profile: str) -> "Scenario": ...
    def get(self, key: str) -> Any: ...
    def to_toml(self) -> str: ...
    def columns(self) -> List[str]: ...
    @property
    def name(self) -> str: ...

class Plant:
    """A simulated plant stepped through the safety supervisor."""

    def __init__(self, scenario: Scenario, profile: str = "passive", period_ms: float = 1.0) -> None: ...
    @staticmethod
    def over_device(
        scenario: Scenario,
        device: str = "example",
        address: Optional[str] = None,
        profile: str = "passive",
        period_ms: float = 1.0,
    ) -> "Plant": ...
    def reset(self) -> Dict[str, Any]: ...
    def muscles(self) -> List[str]: ...
    def step(self, command: Any, dt: float) -> Tuple[Dict[str, Any], Dict[str, Any]]: ...

class DeviceSim:
    """The simulated plant of a scenario behind a Modbus/TCP server."""

    def __init__(
        self,
        scenario: Scenario,
        device: str = "example",
        listen: str = "127.0.0.1:0",
        noise_bar: float = 0.0,
        latency_ms: float = 0.0,
        drop_rate: float = 0.0,
        faults: List[str] = ...,
        seed: int = 1,
    ) -> None: ...
    @property
    def address(self) -> str: ...
    def events(self) -> List[Tuple[float, str]]: ...
    def stop(self) -> None: ...

def presets_list() -> List[str]: ...
class Run:
    """A finished run, kept for its summary."""

    def summary_json(self) -> str: ...

def simulate(
    scenario: Scenario, columns: Optional[List[str]] = None
) -> Tuple[Dict[str, np.ndarray], Run, float]: ...
def design_points(design_json: str) -> Tuple[List[str], List[List[float]]]: ...
def standard_metrics(scenario: Scenario) -> List[str]: ...
def sweep_points(
    base: Scenario,
    keys: List[str],
    points: List[List[float]],
    metrics: Optional[List[str]] = None,
    threads: Optional[int] = None,
    first: int = 0,
) -> Tuple[Dict[str, np.ndarray], List[str]]: ...
def check_sweep(
    base: Scenario,
    keys: List[str],
    points: List[List[float]],
    metrics: Optional[List[str]] = None,
) -> None: ...
def identify(
    csv_text: str,
    source: str,
    laws: List[str],
    starts: int = 10,
    seed: int = 1,
    nominal_length_m: Optional[float] = None,
) -> Tuple[str, List[str]]: ...
def builtin_force_map() -> str: ...
def law_force(
    law: str, coefficients: List[float], nominal_length_m: float, pressure_kpa: List[float], contraction: List[float]
) -> List[float]: ...
def sweep_report(
    keys: List[str],
    metric_names: List[str],
    rows: List[List[float]],
    status: List[str],
    out_dir: str,
    grid: bool = False,
) -> None: ...
