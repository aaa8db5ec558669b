"""Type stubs of the package ``evlap``."""

from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._evlap import TRACE_COLUMNS as TRACE_COLUMNS
from ._evlap import Scenario as Scenario
from ._evlap import ScenarioError as ScenarioError

_Path = Union[str, PathLike]
_F64 = npt.NDArray[np.float64]

__version__: str

class Trace(Dict[str, _F64]):
    summary: Dict[str, Any]
    def __init__(self, columns: Dict[str, _F64], summary: Optional[dict] = ...) -> None: ...
    def to_pandas(self) -> Any: ...

@dataclass
class Race:
    attacks: List[Trace]
    outcome: Dict[str, Any]
    @property
    def trace(self) -> Trace: ...
    def to_pandas(self) -> Any: ...

@dataclass(frozen=True)
class Space:
    dim: int
    lower: _F64
    upper: _F64

@dataclass
class Optimised:
    x: _F64
    cost_s: float
    feasible: bool
    evaluations: int
    steps: int
    outcome: Dict[str, Any]
    strategy_toml: str
    convergence: List[Dict[str, Any]]
    swarm_stop: str
    baseline_target_kmh: float
    bound_s: Optional[float]
    robust: Optional[RobustPlan]
    def write_strategy(self, path: _Path) -> Path: ...
    def convergence_frame(self) -> Any: ...

@dataclass
class RobustPlan:
    x: _F64
    cost_s: float
    feasible: bool
    evaluations: int
    steps: int
    strategy_toml: str
    finish_prob: float
    samples: int
    out_of_sample_cars: int
    deterministic: Dict[str, Any]
    robust: Dict[str, Any]
    convergence: List[Dict[str, Any]]
    @property
    def p_count(self) -> float: ...
    def write_strategy(self, path: _Path) -> Path: ...

@dataclass
class Assessment:
    samples: int
    seed: int
    first_index: int
    counted: int
    p_count: float
    p_count_ci: Tuple[float, float]
    failure_modes: Dict[str, int]
    time_quantiles_s: Dict[str, float]
    inside_margin: int
    outside_margin: int
    counted_outside_margin: int
    margin: float
    drivers: List[Dict[str, Any]]
    steps: int
    table: Dict[str, npt.NDArray[Any]]
    def to_pandas(self) -> Any: ...

ROBUST_DEFAULTS: Dict[str, float]

def simulate(
    scenario: Scenario,
    target_speed_kmh: Optional[float] = ...,
    strategy_path: Optional[_Path] = ...,
    attack: int = ...,
    as_frame: bool = ...,
) -> Any: ...
def race(scenario: Scenario, strategy_path: _Path, lap: bool = ..., as_frame: bool = ...) -> Any: ...
def space(
    scenario: Scenario,
    objective: str = ...,
    target_knots: Optional[int] = ...,
    cap_knots: Optional[int] = ...,
    shifts: str = ...,
) -> Space: ...
def evaluate(
    scenario: Scenario,
    decision_vectors: _F64,
    objective: str = ...,
    target_knots: Optional[int] = ...,
    cap_knots: Optional[int] = ...,
    shifts: str = ...,
    robust: Optional[Tuple[float, int, int]] = ...,
) -> Dict[str, Any]: ...
def bound(
    scenario: Scenario,
    objective: str = ...,
    target_knots: Optional[int] = ...,
    cap_knots: Optional[int] = ...,
    shifts: str = ...,
) -> Dict[str, Any]: ...
def optimise(
    scenario: Scenario,
    evals: Optional[int] = ...,
    time_s: Optional[float] = ...,
    seed: int = ...,
    population: int = ...,
    checkpoint_dir: Optional[_Path] = ...,
    progress: Optional[Callable[[Dict[str, Any]], None]] = ...,
    evaluator: Optional[Callable[[_F64], Tuple[Any, Any, int]]] = ...,
    objective: str = ...,
    target_knots: Optional[int] = ...,
    cap_knots: Optional[int] = ...,
    shifts: str = ...,
    bound: bool = ...,
    robust: Optional[Dict[str, float]] = ...,
    robust_evaluator: Optional[Callable[[_F64], Tuple[Any, Any, int]]] = ...,
) -> Optimised: ...
def robust_key(robust: Dict[str, float], seed: int) -> Tuple[float, int, int]: ...
def assess(
    scenario: Scenario,
    strategy: Union[_Path, Optimised, RobustPlan, Dict[str, Any]],
    samples: int = ...,
    seed: int = ...,
    first_index: int = ...,
    as_frame: bool = ...,
) -> Any: ...
def score(scenario: Scenario, xs: _F64, **space_options: Any) -> Tuple[_F64, Any, int]: ...
