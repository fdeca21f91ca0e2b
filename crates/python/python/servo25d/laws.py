"""The built-in laws as Python callables: ``measurement -> twist``.

    >>> import servo25d
    >>> from servo25d import laws
    >>> classic = laws.Law(servo25d.Scenario.load(
    ...     "default", set={"controller.name": "classic", "controller.z_guess_m": 0.45}))
    >>> classic.name
    'classic'

A law is configured as a scenario's ``[controller]`` table configures it,
``gains = "certified"`` included; calling it gives the twist the Rust law
computes, so a Python controller can wrap one or compare with it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._native import Law, law_names

if TYPE_CHECKING:
    from ._native import Scenario

__all__ = ["Law", "law_names", "of"]


def of(scenario: "Scenario") -> Law:
    """The law of ``scenario``'s ``[controller]`` table."""
    return Law(scenario)
