"""Small typed-config helpers: walk a parsed YAML mapping, check it, build dataclasses.

Every check raises :class:`~mixed_coord.core.errors.ConfigError` with the
dotted field path, the value and what is allowed; unknown keys come with a
"did you mean" suggestion.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping

from .errors import ConfigError, suggest


def join(prefix: str, name: str | int) -> str:
    if isinstance(name, int):
        return f"{prefix}[{name}]"
    return f"{prefix}.{name}" if prefix else str(name)


def check_keys(mapping: Any, allowed: Iterable[str], field: str, required: Iterable[str] = ()) -> dict:
    """Check that ``mapping`` is a mapping with only ``allowed`` keys and all ``required`` ones."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(field, mapping, "must be a mapping of keys to values")
    allowed = list(allowed)
    for key in mapping:
        if key not in allowed:
            raise ConfigError(join(field, str(key)), mapping[key],
                              f"unknown key; allowed keys: {', '.join(allowed)}", hint=suggest(str(key), allowed))
    for key in required:
        if key not in mapping:
            raise ConfigError(join(field, key), None, "is required")
    return dict(mapping)


def number(value: Any, field: str, *, positive: bool = False, nonneg: bool = False, integer: bool = False,
           minimum: float | None = None, maximum: float | None = None) -> float | int:
    """Check a finite number (not bool) with optional bounds; return it as float (or int)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and not math.isfinite(value):
        raise ConfigError(field, value, "must be finite (NaN and inf are not allowed)")
    if ok and integer and float(value) != int(value):
        ok = False
    if not ok:
        raise ConfigError(field, value, "must be " + ("an integer" if integer else "a number"))
    if positive and value <= 0:
        raise ConfigError(field, value, "must be > 0")
    if nonneg and value < 0:
        raise ConfigError(field, value, "must be >= 0")
    if minimum is not None and value < minimum:
        raise ConfigError(field, value, f"must be >= {minimum}")
    if maximum is not None and value > maximum:
        raise ConfigError(field, value, f"must be <= {maximum}")
    return int(value) if integer else float(value)


def vector(value: Any, field: str, length: int | None = None) -> tuple:
    """Check a list of finite numbers (of ``length`` if given); return a tuple of floats."""
    if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
        n = f"{length} " if length is not None else ""
        raise ConfigError(field, value, f"must be a list of {n}numbers")
    return tuple(number(v, join(field, i)) for i, v in enumerate(value))


def choice(value: Any, field: str, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    if value not in allowed:
        raise ConfigError(field, value, f"allowed: {', '.join(map(str, allowed))}", hint=suggest(str(value), allowed))
    return value


def _tupled(v):
    if isinstance(v, list):
        return tuple(_tupled(x) for x in v)
    return v


def build_dataclass(cls, mapping: Any, field: str):
    """Build dataclass ``cls`` from ``mapping``, checking keys and re-raising errors with the field path.

    Lists become tuples (dataclasses here are frozen and hashable); numbers are
    checked to be finite; the class's own ``__post_init__`` validation runs and its
    :class:`ConfigError` is re-raised under ``field``.
    """
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    mapping = check_keys(mapping if mapping is not None else {}, names, field)
    kwargs = {}
    for k, v in mapping.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(join(field, k), v, "must be finite (NaN and inf are not allowed)")
        if isinstance(v, list):
            flat = _flatten(v)
            for x in flat:
                if isinstance(x, float) and not math.isfinite(x):
                    raise ConfigError(join(field, k), v, "must contain only finite numbers")
                if isinstance(x, (str, bool)) or x is None:
                    raise ConfigError(join(field, k), v, "must contain only numbers")
        kwargs[k] = _tupled(v)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(join(field, exc.field), exc.value, exc.allowed, exc.source, exc.hint) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, mapping, f"could not be used: {exc}") from None


def _flatten(v):
    out = []
    for x in v:
        if isinstance(x, (list, tuple)):
            out.extend(_flatten(x))
        else:
            out.append(x)
    return out


def to_plain(obj: Any) -> Any:
    """Dataclasses/tuples/numpy scalars -> plain YAML-able dicts, lists, floats."""
    import numpy as np

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, (list, tuple)):
        return [to_plain(x) for x in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj
