"""Errors raised at the boundary (scenario, topology and option validation).

Every invalid input ends as one :class:`ConfigError` that names the file, the
field, the offending value and what is allowed; the command line prints its
message and exits with status 2.
"""

from __future__ import annotations

import difflib
from typing import Any, Iterable


class ConfigError(ValueError):
    """Invalid scenario, topology, study file or command-line option.

    Parameters
    ----------
    field : str
        Dotted path of the field, e.g. ``gains.unicycle.k_x``.
    value : object
        The value that was given.
    allowed : str
        What is allowed, in words.
    source : str, optional
        The file (or ``--option``) the value came from.
    hint : str, optional
        A suggestion, e.g. "did you mean 'tau_s'?".
    """

    def __init__(self, field: str, value: Any, allowed: str, source: str | None = None,
                 hint: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        self.hint = hint
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = f"{self.source}: " if self.source else ""
        field = self.field or "<top level>"
        msg = f"{where}{field}: invalid value {self.value!r}; {self.allowed}"
        if self.hint:
            msg += f" ({self.hint})"
        return msg

    def with_source(self, source: str) -> "ConfigError":
        """Return the same error attributed to ``source`` (if it had none)."""
        if self.source:
            return self
        return ConfigError(self.field, self.value, self.allowed, source, self.hint)


class SimulationDiverged(RuntimeError):
    """A run whose state became non-finite or whose error exceeded the bound."""

    def __init__(self, robot: int, time_s: float, step: int, reason: str):
        self.robot = robot
        self.time_s = time_s
        self.step = step
        self.reason = reason
        super().__init__(f"robot {robot} diverged at t = {time_s:.4f} s (step {step}): {reason}")


def suggest(name: str, candidates: Iterable[str]) -> str | None:
    """Return a "did you mean" hint for ``name`` among ``candidates``."""
    close = difflib.get_close_matches(str(name), list(candidates), n=1, cutoff=0.5)
    return f"did you mean {close[0]!r}?" if close else None
