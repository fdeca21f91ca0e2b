"""servo25d: the eye-in-hand visual servoing bench, from Python.

The same scenarios, the same judge and the same recordings as ``servo run``:

    >>> import servo25d
    >>> scenario = servo25d.Scenario.load("default", set={"mode": "kinematic"})
    >>> summary = servo25d.run(scenario)
    >>> summary["stop_reason"]
    'converged'

A controller is any callable ``measurement -> twist`` (or an object with
``name`` and ``__call__``); see :class:`Measurement` for what it sees.
Built-in laws are in :mod:`servo25d.laws`, a stepping environment is
:class:`Env` (and :mod:`servo25d.gym` for Gymnasium), sweeps are
:func:`sweep` and :func:`read_sweep`.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

from . import laws
from ._native import (
    SUMMARY_SCHEMA,
    Env,
    Measurement,
    Scenario,
    run,
    shipped_scenarios,
)
from ._native import sweep as _sweep

__all__ = [
    "SUMMARY_SCHEMA",
    "Env",
    "Measurement",
    "Scenario",
    "laws",
    "read_sweep",
    "run",
    "shipped_scenarios",
    "sweep",
]


def sweep(
    scenario: str,
    runs: int,
    out: Union[str, "os.PathLike[str]"],
    *,
    seed: int = 1,
    set: Sequence[str] = (),
    vary: Sequence[str] = (),
    controllers: Sequence[Union[str, Tuple[str, Callable[[Measurement], Any]]]] = (),
    shard: Optional[str] = None,
    record: Sequence[int] = (),
    record_failures: bool = False,
    progress: Union[bool, Callable[[int, int, int], Any]] = True,
) -> dict:
    """Runs ``servo sweep SCENARIO --runs RUNS --out OUT`` with the same
    arguments (``set``, ``vary`` and ``controllers`` as the CLI's repeated
    flags), on all cores, resuming a directory that holds this sweep.

    A controller is a ``--controller`` spec (``"ibvs,controller.k_v=0.5"``) or
    a pair ``(label, controller)`` of a label and a Python controller (a
    callable ``measurement -> twist``), stored in the manifest as
    ``LABEL:python``. Its calls take the GIL, so its episodes advance one
    frame at a time however many cores run them: a Python controller's sweep
    runs at about one core's speed. ``record`` records them as any other.

    ``progress``: ``True`` shows a bar (tqdm's notebook widget in Jupyter,
    its text bar elsewhere, when tqdm is installed; else a line on stderr
    every few seconds), ``False`` nothing, or a callable
    ``progress(done, total, failures)``.
    """
    specs: List[str] = []
    callers: Dict[str, Callable[[Measurement], Any]] = {}
    for controller in controllers:
        if isinstance(controller, str):
            specs.append(controller)
        else:
            label, function = controller
            specs.append(f"{label}:python")
            callers[label] = function
    callback, close = _progress(progress)
    try:
        return _sweep(
            str(scenario),
            runs,
            os.fspath(out),
            seed=seed,
            set=list(set),
            vary=list(vary),
            controllers=specs,
            shard=shard,
            record=list(record),
            record_failures=record_failures,
            progress=callback,
            callers=callers,
        )
    finally:
        close()


def read_sweep(directory: Union[str, "os.PathLike[str]"]) -> Any:
    """The sweep's ``episodes.parquet`` as a ``pyarrow.Table`` (one row an
    episode, each id once; the columns of ``servo sweep``'s file)."""
    import pyarrow.parquet as pq  # type: ignore[import-untyped]

    return pq.read_table(os.path.join(os.fspath(directory), "episodes.parquet"))


def _progress(
    progress: Union[bool, Callable[[int, int, int], Any]],
) -> "tuple[Optional[Callable[[int, int, int], Any]], Callable[[], None]]":
    if callable(progress):
        return progress, lambda: None
    if not progress:
        return None, lambda: None
    try:
        from tqdm.auto import tqdm  # type: ignore[import-untyped]
    except ImportError:
        return _StderrProgress(), lambda: None
    bar: Any = None

    def tell(done: int, total: int, failures: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, initial=done - 1, unit="episode")
        bar.update(done - bar.n)
        bar.set_postfix(failures=failures, refresh=False)

    def close() -> None:
        if bar is not None:
            bar.close()

    return tell, close


class _StderrProgress:
    """A line on stderr every few seconds: where tqdm is not installed."""

    def __init__(self) -> None:
        import time

        self._clock = time.monotonic
        self._last = self._clock()

    def __call__(self, done: int, total: int, failures: int) -> None:
        now = self._clock()
        if now - self._last >= 5.0 or done == total:
            self._last = now
            print(f"sweep: {done}/{total} episodes, {failures} failures", file=sys.stderr)
