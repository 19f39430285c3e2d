"""Type stubs of the native module `pwlctl._pwlctl` (the Rust engine)."""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

ControllerName = Literal["pid", "mrac", "switch"]
SignalName = Literal["u_pid", "u_mrac", "blend", "criterion", "handover", "ident"]
PathLike = Union[str, os.PathLike]
PlantFn = Callable[[float, npt.NDArray[np.float64], float], Sequence[float]]

class RunError(RuntimeError):
    """A run or a controller step that cannot go on (the controller refused a sample, a Python
    plant raised; the plant's exception is the ``__cause__``)."""

class ScenarioError(ValueError):
    """A scenario, study or override that is not valid; ``str(e)`` is the CLI's
    ``FILE: KEY: REASON``."""

    file: str
    key: str
    reason: str

class Scenario:
    """A validated scenario: the TOML file of docs/scenario-format.md, every default applied."""

    @staticmethod
    def from_file(path: PathLike, check: bool = True) -> Scenario:
        """Reads and validates a scenario file; ``check=False`` skips building the controllers
        (as ``pwlctl analyze``)."""
    @staticmethod
    def from_toml(
        text: str, base: Optional[PathLike] = None, file: str = "<string>", check: bool = True
    ) -> Scenario:
        """Parses and validates scenario text (``base``: folder for relative CSV paths)."""
    @staticmethod
    def from_dict(
        d: Dict[str, Any], base: Optional[PathLike] = None, check: bool = True
    ) -> Scenario:
        """A scenario from a dict with the TOML file's schema (``None`` values left out)."""
    def with_overrides(self, overrides: Dict[str, Any]) -> Scenario:
        """The same scenario with values set at dotted key paths, validated again."""
    def to_toml(self) -> str:
        """The file, with every override applied, as TOML text."""
    def to_dict(self) -> Dict[str, Any]:
        """The file as a dict (the schema of ``from_dict``)."""
    def run(
        self,
        controller: Optional[ControllerName] = None,
        signals: Union[None, Literal["all"], SignalName, Sequence[SignalName]] = None,
    ) -> RunResult:
        """Runs a controller with the scenario's solver (GIL released)."""
    def controller(
        self,
        kind: Optional[ControllerName] = None,
        method: Optional[Literal["rk4", "euler"]] = None,
    ) -> Controller:
        """The controller in its sampled-data form, stepped one sample at a time."""
    def simulate(
        self,
        plant: Any,
        controller: Optional[ControllerName] = None,
        x0: Optional[Sequence[float]] = None,
        method: Optional[Literal["rk4", "euler"]] = None,
        substeps: Optional[int] = None,
        signals: Union[None, Literal["all"], SignalName, Sequence[SignalName]] = None,
    ) -> RunResult:
        """Runs a plant written in Python (``f(t, x, u) -> dx/dt``, or an object with
        ``measure()`` and ``advance(u, dt)``) against a controller of this scenario in the
        sampled-data loop."""
    def check(self) -> None:
        """Builds every controller whose sections are present."""
    def reference(self, t: Union[float, Sequence[float], npt.NDArray[np.float64]]) -> Any:
        """The reference r(t) (a float, or an array for an array of times)."""
    def region_of(self, x: Sequence[float]) -> Optional[int]:
        """The region (1-based) of a plant state, ``None`` outside the partition."""
    @property
    def name(self) -> str: ...
    @property
    def file(self) -> str: ...
    @property
    def base_dir(self) -> Optional[str]: ...
    @property
    def description(self) -> Optional[str]: ...
    @property
    def n(self) -> int:
        """Number of states."""
    @property
    def n_regions(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def steps(self) -> int:
        """Samples after t = 0 (a trace has steps + 1 rows)."""
    @property
    def t_end(self) -> float: ...
    @property
    def x0(self) -> npt.NDArray[np.float64]: ...
    @property
    def controller_kind(self) -> ControllerName: ...
    @property
    def solver(self) -> Literal["joint_rk4", "sampled", "adaptive"]: ...
    @property
    def windows(self) -> List[str]: ...
    @property
    def plant(self) -> Dict[str, List[npt.NDArray[np.float64]]]:
        """``{"a": [A_i], "b": [b_i], "c": [c_i]}``: x' = A_i x + b_i u + c_i in region i."""
    @property
    def halfspaces(self) -> List[List[Tuple[List[float], float]]]:
        """Per region, the half-spaces ``(row, rhs)``: row . x <= rhs."""

class RunResult:
    """The result of a run."""

    @property
    def status(self) -> Literal["completed", "diverged", "outside_partition", "step_size_underflow"]: ...
    @property
    def status_t(self) -> Optional[float]: ...
    @property
    def controller(self) -> ControllerName: ...
    @property
    def metrics(self) -> Dict[str, Dict[str, Any]]:
        """Per window name, the metrics object of summary.json."""
    def summary(self) -> Dict[str, Any]:
        """The whole summary.json of ``pwlctl run``, with its ``provenance`` (``command``: the
        ``run``/``simulate`` call)."""
    @property
    def handovers(self) -> List[Dict[str, Any]]:
        """``[{"t": s, "region": i}]`` (region 1-based)."""
    @property
    def crossings(self) -> List[Dict[str, Any]]: ...
    @property
    def trace(self) -> Dict[str, npt.NDArray[Any]]:
        """The trace.csv columns (and the optional signals asked for) as numpy arrays."""
    def to_pandas(self) -> Any:
        """The trace as a pandas DataFrame."""
    def to_csv(self, path: PathLike) -> None:
        """Writes trace.csv as ``pwlctl run`` does."""
    def window_metrics(
        self, start: float, end: float, start_inclusive: bool = True, end_inclusive: bool = True
    ) -> Optional[Dict[str, Any]]: ...
    @property
    def windows(self) -> List[str]: ...
    def __len__(self) -> int: ...

class Controller:
    """A controller in its sampled-data form (the firmware's step)."""

    def step(self, r: float, x: Sequence[float], dt: float) -> ControlOutput:
        """u for (r, x) now, then the controller advanced over dt; raises ValueError for bad
        input and RunError for a state outside every region (state unchanged)."""
    def reset(self) -> None: ...
    @property
    def n(self) -> int: ...
    @property
    def kind(self) -> ControllerName: ...

class ControlOutput:
    """One step's control and diagnostics."""

    u: float
    u_pid: float
    u_mrac: float
    region: int
    ref_region: int
    stage: Literal["pid", "mrac"]
    handover: bool
    criterion: Optional[float]
    blend: float
    k: Optional[float]
    @property
    def xm(self) -> npt.NDArray[np.float64]: ...
    @property
    def e(self) -> npt.NDArray[np.float64]: ...
    @property
    def F(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def x_hat(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def ident(self) -> Optional[Tuple[npt.NDArray[np.float64], float, float]]: ...
    def to_dict(self) -> Dict[str, Any]: ...

def compare(scenario: Scenario, variants: Sequence[str]) -> List[Dict[str, Any]]:
    """The rows of compare.json for each variant (``"pid"``, ``"switch:identifier"``, ...)."""

def robustness(
    scenario: Scenario,
    variants: Sequence[str],
    plants: int = 100,
    spread: float = 0.2,
    seed: int = 1,
) -> Dict[str, Any]:
    """The study of ``pwlctl robustness --json``, with its ``provenance`` (``command``: this
    call)."""

def analyze(scenario: Scenario) -> Dict[str, Any]:
    """The analysis of ``pwlctl analyze --json``, with its ``provenance`` (``command``: this
    call)."""

def reproduce(preset: Literal["eq43", "eq45", "all"] = "all") -> Dict[str, Any]:
    """tables.json of ``pwlctl reproduce``, with its ``provenance`` (the presets under
    ``builtin``; ``command``: this call)."""

def sweep_plan(study: Dict[str, Any]) -> Tuple[List[str], int]: ...
def sweep_rows(study: Dict[str, Any], indices: Sequence[int]) -> List[list]: ...
