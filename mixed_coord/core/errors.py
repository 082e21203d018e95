"""Errors raised at the boundary (scenario, topology and option validation).

Every invalid input ends as one :class:`ConfigError` that names the file, the
field, the offending value and what is allowed; the command line prints its
message and exits with status 2. Values quoted into messages go through
:func:`quote`, so a message stays one readable line whatever was given (a
whole file, a long list).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

#: Longest quoted value (characters) before :func:`quote` cuts it.
QUOTE_LIMIT = 80


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for a message, cut to at most ``limit`` characters plus its size.

    Parameters
    ----------
    value : object
        What the user gave (a string, a number, a list, ...).
    limit : int, optional
        Longest quote kept whole; a longer one is cut and ends in ``...``.

    Returns
    -------
    str
        The repr when it fits, e.g. ``'ring'``; otherwise its first characters,
        an ellipsis (inside the quotes for a string) and the full size:
        ``'root:x:0:0:...' (2345 characters)`` for a string, ``[1, 2, ...]
        (5000 items)`` for a list, tuple or mapping, ``(N characters)`` of the
        repr otherwise.
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    if isinstance(value, str):
        # Cut the string, not its repr, so the quotes stay balanced and no escape is split.
        keep = limit
        while keep > 0 and len(repr(value[:keep])) > limit - 3:
            keep -= 1
        head = repr(value[:keep])
        return f"{head[:-1]}...{head[-1]} ({len(value)} characters)"
    size = (
        f"{len(value)} items" if isinstance(value, (list, tuple, dict, set, frozenset)) else f"{len(text)} characters"
    )
    return f"{text[: limit - 3]}... ({size})"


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

    def __init__(self, field: str, value: Any, allowed: str, source: str | None = None, hint: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        self.hint = hint
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = f"{self.source}: " if self.source else ""
        field = self.field or "<top level>"
        if len(field) > QUOTE_LIMIT:  # a field path can hold a user's key
            field = f"{field[: QUOTE_LIMIT - 3]}... ({len(field)} characters)"
        msg = f"{where}{field}: invalid value {quote(self.value)}; {self.allowed}"
        if self.hint:
            msg += f" ({self.hint})"
        return msg

    def with_source(self, source: str) -> ConfigError:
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
    return f"did you mean {quote(close[0])}?" if close else None
