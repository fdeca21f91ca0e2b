"""Typed interface of the extension module ``servo25d._native`` (Rust, pyo3)."""

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "Scenario",
    "Measurement",
    "Law",
    "Env",
    "shipped_scenarios",
    "law_names",
    "run",
    "sweep",
    "SUMMARY_SCHEMA",
]

SUMMARY_SCHEMA: str
"""The schema of a run's summary, ``servo.run/N`` (as ``servo run --json``)."""

_SetValue = Union[bool, int, float, str, Sequence[Any], Mapping[str, Any]]

@final
class Scenario:
    """A shipped scenario or a TOML file with overrides, resolved against its
    robot and validated, as ``servo run`` loads it."""

    @staticmethod
    def load(
        name_or_path: str,
        set: Optional[Union[Mapping[str, _SetValue], Sequence[str]]] = None,
    ) -> Scenario:
        """Loads ``name_or_path``; ``set`` maps dotted keys to values
        (``{"camera.noise_px": 0.0}``) or lists ``KEY=VALUE`` lines. A bad
        key or value raises ``ValueError`` with the CLI's message."""
    def check(self) -> List[str]:
        """``servo scenario check``: the gain check too; returns the warnings."""
    def to_toml(self) -> str:
        """The fully resolved scenario as TOML (``servo scenario print``)."""
    def with_overrides(
        self, set: Union[Mapping[str, _SetValue], Sequence[str]]
    ) -> Scenario:
        """This scenario with more overrides, applied after its own."""
    @property
    def name(self) -> str:
        """The scenario's name."""
    @property
    def source(self) -> str:
        """The name or path it was loaded from."""
    @property
    def overrides(self) -> List[str]:
        """Its overrides as ``KEY=VALUE`` lines."""
    @property
    def controller(self) -> str:
        """The scenario's own law."""
    @property
    def duration_s(self) -> float:
        """The run's time budget, s."""
    @property
    def seed(self) -> int:
        """The seed of every random stream of a run."""
    @property
    def camera_period_s(self) -> float:
        """The camera period, s."""

@final
class Measurement:
    """What a controller may see of one frame; nothing true. Arrays are
    read-only; row ``i`` of a per-feature array is feature ``ids[i]``."""

    @property
    def ids(self) -> npt.NDArray[np.uint32]:
        """Feature ids, shape (N,)."""
    @property
    def pixels(self) -> npt.NDArray[np.float64]:
        """Current image points, pixels, shape (N, 2) (eq. 6)."""
    @property
    def desired_pixels(self) -> npt.NDArray[np.float64]:
        """Desired image points, pixels, shape (N, 2) (eq. 8)."""
    @property
    def normalized(self) -> npt.NDArray[np.float64]:
        """Current normalized coordinates, shape (N, 2) (eq. 5)."""
    @property
    def desired_normalized(self) -> npt.NDArray[np.float64]:
        """Desired normalized coordinates, shape (N, 2) (eq. 7)."""
    @property
    def alpha(self) -> npt.NDArray[np.float64]:
        """Depth ratios z_i*/z_i from the homography, shape (N,) (eqs. 10-11)."""
    @property
    def rotation(self) -> npt.NDArray[np.float64]:
        """R, from the desired camera frame F* to the current F, shape (3, 3)."""
    @property
    def x_h(self) -> npt.NDArray[np.float64]:
        """x_h = x_f / d*, shape (3,)."""
    @property
    def normal(self) -> npt.NDArray[np.float64]:
        """n*, the plane's unit normal in F*, shape (3,)."""
    @property
    def flange_rotation(self) -> npt.NDArray[np.float64]:
        """R_0, the flange orientation in the base frame from the encoders, shape (3, 3)."""
    @property
    def time_s(self) -> float:
        """The frame's time, s."""
    @property
    def camera_period_s(self) -> float:
        """The camera period, s."""
    @property
    def valid(self) -> bool:
        """Whether the measurement passes the check every built-in law makes."""

@final
class Law:
    """A built-in law configured by a scenario's ``[controller]`` table."""

    def __new__(cls, scenario: Scenario) -> Law:
        """The law of ``scenario``'s ``[controller]`` table."""
    @property
    def name(self) -> str:
        """The law's name, as in summaries."""
    def validate(self) -> List[str]:
        """The law's configuration check: its warnings, or ``ValueError``."""
    def __call__(self, measurement: Measurement) -> npt.NDArray[np.float64]:
        """The twist ``[v_e, w_e]`` for this frame, shape (6,)."""

@final
class Env:
    """A scenario's run stepped one camera frame at a time."""

    def __new__(cls, scenario: Scenario) -> Env:
        """An environment over ``scenario``; the caller commands the twist."""
    def reset(self, seed: Optional[int] = None) -> Dict[str, Any]:
        """Teaches and returns the first frame: ``tick``, ``time_s``,
        ``measurement`` (``Measurement`` or ``None``), ``image``."""
    def step(
        self, twist: Union[Sequence[float], npt.NDArray[np.float64]]
    ) -> Tuple[Dict[str, Any], Dict[str, Any]]:
        """Commands ``twist`` for one camera period: the next frame and the
        event (``stopped``, ``stop_reason``, ``fault``, ``true_error``,
        ``time_s``, ``frames_left``, and ``summary`` once stopped)."""
    @property
    def desired_pixels(self) -> npt.NDArray[np.float64]:
        """The taught image points, pixels, shape (N, 2)."""
    @property
    def running(self) -> bool:
        """Whether a run is in progress."""
    @property
    def camera_period_s(self) -> float:
        """The camera period, s: one step."""
    @property
    def duration_s(self) -> float:
        """The run's time budget, s."""
    @property
    def feature_count(self) -> int:
        """The number of target features."""
    @property
    def image_shape(self) -> Optional[Tuple[int, int]]:
        """``(height, width)`` of the rendered frame, or ``None``."""

def shipped_scenarios() -> List[str]:
    """The shipped scenarios' names (``servo scenario list``)."""

def law_names() -> List[str]:
    """The built-in laws' names."""

def run(
    scenario: Scenario,
    controller: Optional[Callable[[Measurement], Any]] = None,
    rrd: Optional[Union[str, os.PathLike[str]]] = None,
) -> Dict[str, Any]:
    """Runs ``scenario`` to its stop and returns the summary of
    ``servo run --json``."""

def sweep(
    scenario: str,
    runs: int,
    out: Union[str, os.PathLike[str]],
    *,
    seed: int = 1,
    set: Sequence[str] = ...,
    vary: Sequence[str] = ...,
    controllers: Sequence[str] = ...,
    shard: Optional[str] = None,
    record: Sequence[int] = ...,
    record_failures: bool = False,
    progress: Optional[Callable[[int, int, int], Any]] = None,
    callers: Optional[Mapping[str, Callable[[Measurement], Any]]] = None,
) -> Dict[str, Any]:
    """``servo sweep`` over the library's episode runner; ``callers`` maps
    the labels of ``LABEL:python`` variants to Python controllers."""
