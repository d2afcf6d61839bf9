"""labc: linear-algebra-based trajectory-tracking controllers.

Declare an affine-in-control plant with a ``labc_model!`` declaration, get its LABC controller
(interpreted, bit for bit what the compiled controller computes), check its gains, simulate it
against a true plant and emit it as standalone Rust or C99 source.
"""

from collections.abc import Mapping, Sequence
from os import PathLike
from typing import Any, Optional, Union

import numpy as np
import numpy.typing as npt

__version__: str

ArrayLike = Union[npt.NDArray[np.floating[Any]], Sequence[float]]
Params = Union[None, Mapping[str, float], Sequence[float]]
Gains = Union[float, Mapping[str, float]]
Integral = Union[None, float, Mapping[str, Union[float, Sequence[float]]]]
Table = Mapping[str, Any]

class LabcError(Exception):
    """Every error labc raises (besides ValueError and TypeError for malformed arguments)."""

class DeclarationError(LabcError):
    """A declaration that does not parse or derive."""

    line: Optional[int]
    """The first message's line in the declaration (None when it has no place)."""
    column: Optional[int]
    """The first message's column (1-based)."""
    messages: list[str]
    """Every message, each at its ``line:column``."""

class DesignError(LabcError):
    """A setting the design refuses: a gain out of range, a bad period, integral action for a
    design without it, a model without a design."""

class StepError(LabcError):
    """A step that cannot be taken; the controller's memory is left as it was."""

class SimulationError(LabcError):
    """A scenario or simulation that cannot be set up or run."""

class Model:
    """A plant declared with ``labc_model!``, read at run time and derived as the macro does."""

    def __init__(self, source: str, name: Optional[str] = None) -> None:
        """Reads the declaration from ``source`` (a Rust file's text or the item alone);
        ``name`` picks one model when it declares several."""
    @staticmethod
    def from_file(path: Union[str, PathLike[str]], name: Optional[str] = None) -> "Model":
        """Reads the model from a Rust source file."""
    @staticmethod
    def builtin(name: str) -> "Model":
        """One of the models labc ships (``builtin_models()``)."""
    @property
    def name(self) -> str: ...
    @property
    def states(self) -> list[str]: ...
    @property
    def inputs(self) -> list[str]: ...
    @property
    def params(self) -> list[str]: ...
    @property
    def tracked(self) -> list[str]:
        """The tracked states, in the references' order (empty without a design)."""
    @property
    def sacrificed(self) -> list[str]: ...
    @property
    def gains(self) -> list[str]:
        """The gains' names in the controller's order."""
    @property
    def has_design(self) -> bool: ...
    @property
    def continuous(self) -> bool:
        """Whether the design is in continuous time (its step reads ``rates``)."""
    @property
    def input_limits(self) -> list[Optional[float]]: ...
    def derive(self) -> str:
        """The derivation, step by step (as ``labc derive`` prints it)."""
    def derivative(
        self, x: ArrayLike, u: ArrayLike, params: Params = None
    ) -> npt.NDArray[np.float64]:
        """``f(x) + g(x) u`` at ``x``, ``u``."""
    def controller(
        self,
        params: Params,
        gains: Gains,
        period: float,
        extrapolation: Optional[str] = None,
        integral: Integral = None,
    ) -> "Controller":
        """The model's LABC controller, interpreted. ``gains``: a number, a dict by state, or
        ``{"tracked": k, "sacrificed": k}``; ``extrapolation``: ``"zero"``, ``"first"``,
        ``"second"`` or ``"quadratic"``; ``integral``: ``K`` or ``{"ki", "window", "limit",
        "back_calculation"}``."""
    def check(
        self,
        params: Params = None,
        gains: Optional[Gains] = None,
        period: float = 0.1,
        *,
        extrapolation: Optional[str] = None,
        integral: Integral = None,
        speed: float = 0.3,
        heading: float = 0.0,
        radius: Optional[float] = None,
        flow: bool = False,
        cascades: bool = False,
    ) -> "CheckResult":
        """``labc check``: the linearised closed loop on the design's own model."""

class CheckResult:
    """What ``Model.check`` found."""

    rho: float
    """The spectral radius of the linearised loop (stable below 1)."""
    verdict: str
    """``"stable"``, ``"marginal"`` or ``"unstable"``."""
    stable: bool
    gains: list[tuple[str, float]]
    modes: list[dict[str, Any]]
    """Slowest first: ``eigenvalue`` (complex), ``modulus``, ``multiplicity``, ``lives_in``."""
    levels: list[dict[str, Any]]
    """``level``, ``rows``, ``decides``, ``lag``."""
    slowest_in: list[str]
    speed: float
    design_map: str
    warnings: list[str]
    cascades: Optional[list[tuple[str, Union[float, str]]]]
    text: str
    """The text ``labc check`` prints."""

class Controller:
    """A tracking controller (``Model.controller`` or ``Controller.from_spec``)."""

    @staticmethod
    def from_spec(spec: Table, period: float) -> "Controller":
        """A controller labc ships, compiled, from a scenario ``[[controller]]`` table."""
    def step(
        self,
        state: ArrayLike,
        ref_now: ArrayLike,
        ref_next: Optional[ArrayLike] = None,
        *,
        rates: Optional[ArrayLike] = None,
        accels: Optional[ArrayLike] = None,
        ahead: Optional[Sequence[ArrayLike]] = None,
        measured: Optional[Sequence[Optional[float]]] = None,
        time: float = 0.0,
    ) -> npt.NDArray[np.float64]:
        """The command for the measured state and the reference (raises ``StepError``)."""
    def applied(self, u: ArrayLike) -> None:
        """The input the plant actually received."""
    def reset(self) -> None:
        """Clears the memory."""
    @property
    def memory(self) -> Optional[dict[str, float]]:
        """The memory by label (None for a compiled controller)."""
    @property
    def sacrificed_reference(self) -> Optional[list[float]]: ...
    @property
    def clamped(self) -> bool: ...
    @property
    def name(self) -> str: ...
    @property
    def states(self) -> list[str]: ...
    @property
    def inputs(self) -> list[str]: ...
    @property
    def tracked(self) -> list[str]: ...
    @property
    def sacrificed(self) -> list[str]: ...
    @property
    def period(self) -> float: ...
    @property
    def continuous(self) -> bool: ...

class Run:
    """One controller's simulated run."""

    name: str
    t: npt.NDArray[np.float64]
    states: npt.NDArray[np.float64]
    reference: npt.NDArray[np.float64]
    commands: npt.NDArray[np.float64]
    applied: npt.NDArray[np.float64]
    saturated: npt.NDArray[np.bool_]
    state_names: list[str]
    tracked_names: list[str]
    command_names: list[str]
    input_names: list[str]
    metrics: dict[str, Any]
    """``cost`` (eq. (45)), ``cost_after_settle``, ``iae``, ``ise``, ``max_error``, ``effort``,
    ``saturated_fraction``, ``saturated_after_settle``, ``clamped_fraction``, ``chatter``,
    ``max_violation``."""

def simulate(
    plant: Union[Model, str, Table],
    controllers: Union[Controller, Sequence[Controller], Mapping[str, Controller]],
    reference: Table,
    duration: float,
    *,
    params: Params = None,
    initial: Union[None, Mapping[str, float], Sequence[float]] = None,
    limits: Union[None, Mapping[str, float], Sequence[Optional[float]]] = None,
    substeps: int = 10,
    settle_time: Optional[float] = None,
    disturbances: Optional[Sequence[Table]] = None,
) -> dict[str, Run]:
    """Runs each controller against the plant on the reference (the loop in Rust)."""

def run_scenario(
    path: Union[str, PathLike[str]], controller: Optional[str] = None
) -> dict[str, Run]:
    """Runs a scenario file as ``labc run`` does."""

def emit(
    source: str,
    model: Optional[str] = None,
    lang: str = "rust",
    float: str = "f64",
    no_std: bool = False,
    prefix: Optional[str] = None,
    header: Optional[str] = None,
) -> str:
    """The model as standalone Rust, or the C99 ``.c`` file (``lang="c"``)."""

def emit_files(
    source: str,
    model: Optional[str] = None,
    lang: str = "rust",
    float: str = "f64",
    no_std: bool = False,
    prefix: Optional[str] = None,
    stem: Optional[str] = None,
) -> dict[str, str]:
    """Every file ``labc emit`` writes, by file name."""

def builtin_models() -> list[str]:
    """The models labc ships."""

def plant_presets() -> dict[str, dict[str, dict[str, float]]]:
    """The built-in plants' parameter sets, by plant and preset."""
