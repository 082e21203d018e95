"""Small typed-config helpers: walk a parsed YAML mapping, check it, build dataclasses.

Every check raises :class:`~mixed_coord.core.errors.ConfigError` with the
dotted field path, the value and what is allowed; unknown keys come with a
"did you mean" suggestion.

A file format is declared as a list of :class:`Field` (path, type, default,
check, description, once each) and :class:`Derived` steps: its defaults
(:func:`defaults_of`), its validation (``resolve`` in order) and its field
table (:func:`markdown_table`) all come from that list.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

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
            raise ConfigError(
                join(field, str(key)),
                mapping[key],
                f"unknown key; allowed keys: {', '.join(allowed)}",
                hint=suggest(str(key), allowed),
            )
    for key in required:
        if key not in mapping:
            raise ConfigError(join(field, key), None, "is required")
    return dict(mapping)


def number(
    value: Any,
    field: str,
    *,
    positive: bool = False,
    nonneg: bool = False,
    integer: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
) -> float | int:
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


# ---------------------------------------------------------------- declared fields


@dataclass(frozen=True)
class Check:
    """A field's validator ``fn(value, path, resolution) -> typed value`` and, for the field table, what it allows."""

    fn: Callable[[Any, str, Resolution], Any]
    allowed: str

    def __call__(self, value: Any, path: str, res: Resolution) -> Any:
        return self.fn(value, path, res)


positive = Check(lambda v, p, r: number(v, p, positive=True), "> 0")
nonneg = Check(lambda v, p, r: number(v, p, nonneg=True), ">= 0")
positive_int = Check(lambda v, p, r: number(v, p, integer=True, positive=True), "integer > 0")


def one_of(allowed: Iterable[str]) -> Check:
    """The check of a field that takes one of ``allowed`` (in that order in messages and the table)."""
    allowed = tuple(allowed)
    return Check(lambda v, p, r: choice(v, p, allowed), ", ".join(f"`{a}`" for a in allowed))


@dataclass(frozen=True)
class Field:
    """One field of a file, declared once: its default, its check and its documentation.

    Parameters
    ----------
    path : str
        Dotted path in the file (``time.ts_s``); a one-part path is a whole section.
    type : str
        The YAML type, as the field table writes it.
    default : Any
        The value a file that leaves the field out gets.
    doc : str
        What it means, with units.
    check : Check, optional
        Validates the (merged) value and returns the typed one; None: the field is
        validated together with others by a :class:`Derived` step.
    attr : str, optional
        The attribute of the built object that the check's result becomes.
    shown : callable, optional
        ``shown(value, resolution)``: how the normalised mapping writes the field
        (default: as given).
    allowed : str, optional
        The table's "allowed" text (default: the check's).
    rows : callable, optional
        ``rows(field)`` -> the table rows of a field documented part by part
        (a section whose parts come from a registry).
    """

    path: str
    type: str
    default: Any
    doc: str
    check: Check | None = None
    attr: str | None = None
    shown: Callable[[Any, Resolution], Any] | None = None
    allowed: str | None = None
    rows: Callable[[Field], list] | None = None

    def resolve(self, res: Resolution) -> None:
        if self.check is None:
            return
        value = self.check(lookup(res.data, self.path), self.path, res)
        res.checked[self.path] = value
        if self.attr:
            res.values[self.attr] = value

    def table_rows(self) -> list:
        """(path, type, default, allowed, description) rows of the field table."""
        if self.rows is not None:
            return self.rows(self)
        allowed = self.allowed if self.allowed is not None else (self.check.allowed if self.check else "")
        return [(self.path, self.type, self.default, allowed, self.doc)]


@dataclass(frozen=True)
class Derived:
    """An attribute built from fields resolved before it (``build(resolution)``), e.g. per-link delays in samples."""

    attr: str
    build: Callable[[Resolution], Any]

    def resolve(self, res: Resolution) -> None:
        res.values[self.attr] = self.build(res)

    def table_rows(self) -> list:
        return []


@dataclass
class Resolution:
    """The state of one build: the file's mapping, the merged one, and what has been resolved so far."""

    raw: dict
    data: dict
    base_dir: Any = None
    values: dict = dataclasses.field(default_factory=dict)  # attribute -> value
    checked: dict = dataclasses.field(default_factory=dict)  # field path -> checked value


def lookup(data: Mapping, path: str) -> Any:
    """The value at dotted ``path``; a part that is not a mapping is an error at its path."""
    node, walked = data, ""
    for part in path.split("."):
        if not isinstance(node, Mapping):
            raise ConfigError(walked, node, "must be a mapping of keys to values")
        node, walked = node[part], join(walked, part)
    return node


def assign(data: dict, path: str, value: Any) -> None:
    """Set dotted ``path`` in ``data`` (creating mappings on the way)."""
    *head, last = path.split(".")
    for part in head:
        data = data.setdefault(part, {})
    data[last] = value


def defaults_of(fields: Iterable, sections: Iterable[str]) -> dict:
    """The nested mapping of every field's default, sections in ``sections`` order, fields in declaration order."""
    fields = [f for f in fields if isinstance(f, Field)]
    out: dict = {}
    for sec in sections:
        for f in fields:
            if f.path.split(".")[0] == sec:
                assign(out, f.path, copy.deepcopy(f.default))
    return out


def param_docs(cls) -> dict:
    """``name -> description`` from the numpy-style ``Parameters`` section of ``cls``'s docstring.

    An entry naming several parameters (``a_m, b_m : float``) gives each the
    text prefixed by the names; one without text gives ``""``.
    """
    lines = (inspect.getdoc(cls) or "").splitlines()
    try:
        start = (
            next(
                i
                for i, ln in enumerate(lines[:-1])
                if ln.strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"}
            )
            + 2
        )
    except StopIteration:
        return {}
    out, names, text = {}, [], []

    def flush():
        for n in names:
            out[n] = (f"{', '.join(names)}: " if len(names) > 1 and text else "") + " ".join(text)

    for ln in lines[start:]:
        if ln and not ln[0].isspace():
            if " : " not in ln:
                break  # the next section's title
            flush()
            names, text = [n.strip() for n in ln.split(" : ")[0].split(",")], []
        elif ln.strip():
            text.append(ln.strip())
    flush()
    return out


def yaml_inline(value: Any) -> str:
    """``value`` as one line of YAML flow style (``{kind: circle, radius_m: 1.0}``, ``null``, ``[]``)."""
    import yaml

    text = yaml.safe_dump(to_plain(value), default_flow_style=True, sort_keys=False, width=10**9)
    return text.strip().removesuffix("...").strip()


def markdown_table(fields: Iterable, sections: Iterable[str]) -> str:
    """The Markdown table of ``fields`` (field, type, default, allowed, description), grouped by section."""

    def cell(text: str) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    fields = list(fields)
    out = ["| field | type | default | allowed | description |", "| --- | --- | --- | --- | --- |"]
    for sec in sections:
        for f in fields:
            if isinstance(f, Field) and f.path.split(".")[0] == sec:
                for path, typ, default, allowed, doc in f.table_rows():
                    out.append(
                        f"| `{path}` | {cell(typ)} | `{cell(yaml_inline(default))}` | {cell(allowed)} | {cell(doc)} |"
                    )
    return "\n".join(out) + "\n"
