"""Type stubs of the compiled core ``evlap._evlap`` (use the package ``evlap`` instead)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]

TRACE_COLUMNS: List[str]

class ScenarioError(ValueError):
    """Bad input: ``file`` at fault, ``field`` path in it (or None), ``message``."""

    file: str
    field: Optional[str]
    message: str

class Scenario:
    @staticmethod
    def load(path: _Path) -> "Scenario": ...
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def text(self) -> str: ...
    @property
    def lap_m(self) -> float: ...
    @property
    def attacks(self) -> int: ...
    @property
    def has_uncertainty(self) -> bool: ...

def simulate(
    scenario: Scenario,
    target_speed_kmh: Optional[float] = None,
    strategy_path: Optional[str] = None,
    attack: int = 1,
) -> Tuple[Dict[str, npt.NDArray[np.float64]], str]: ...
def race(
    scenario: Scenario, strategy_path: str, lap: bool = False
) -> Tuple[List[Dict[str, npt.NDArray[np.float64]]], str]: ...
def space(
    scenario: Scenario,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
) -> Tuple[int, npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def evaluate(
    scenario: Scenario,
    xs: npt.NDArray[np.float64],
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
    robust: Optional[Tuple[float, int, int]] = None,
) -> Dict[str, Any]: ...
def bound(
    scenario: Scenario,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
    bound: bool = True,
) -> str: ...
def assess(
    scenario: Scenario,
    strategy_path: _Path,
    samples: int = 2000,
    seed: int = 1,
    first_index: int = 0,
) -> Tuple[str, Dict[str, Any]]: ...
def robust_search(
    scenario: Scenario,
    x: List[float],
    finish_prob: float = 0.95,
    samples: int = 32,
    evals: int = 2000,
    seed: int = 1,
    population: int = 48,
    checkpoint_dir: Optional[str] = None,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    evaluator: Optional[
        Callable[[npt.NDArray[np.float64]], Tuple[Any, Any, int]]
    ] = None,
    out_of_sample: int = 2000,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
) -> str: ...
def optimise(
    scenario: Scenario,
    evals: Optional[int] = None,
    time_s: Optional[float] = None,
    seed: int = 1,
    population: int = 48,
    checkpoint_dir: Optional[str] = None,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    evaluator: Optional[
        Callable[[npt.NDArray[np.float64]], Tuple[Any, Any, int]]
    ] = None,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
    bound: bool = True,
) -> str: ...
def assess(
    scenario: Scenario,
    strategy_path: _Path,
    samples: int = 2000,
    seed: int = 1,
    first_index: int = 0,
) -> Tuple[str, Dict[str, Any]]: ...
def robust_search(
    scenario: Scenario,
    x: List[float],
    finish_prob: float = 0.95,
    samples: int = 32,
    evals: int = 2000,
    seed: int = 1,
    population: int = 48,
    checkpoint_dir: Optional[str] = None,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    evaluator: Optional[
        Callable[[npt.NDArray[np.float64]], Tuple[Any, Any, int]]
    ] = None,
    out_of_sample: int = 2000,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
) -> str: ...
