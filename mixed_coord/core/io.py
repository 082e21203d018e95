"""File helpers: YAML reading with clear errors, atomic writes, plain JSON values.

Every YAML a user writes (scenario, topology, study and trace files, the
values of ``--set``, the scenario a bag records) is parsed by
:func:`load_yaml`, so a value means the same wherever it is written. Every
JSON the commands print or write goes through :func:`jsonable`, so a
non-finite number reads the same in every file.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tempfile
from pathlib import Path

import yaml

from .errors import ConfigError


class ConfigLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads YAML 1.2 core-schema floats.

    PyYAML follows YAML 1.1, whose floats need a dot in the mantissa and a
    sign in the exponent, so ``5e-3``, ``1e6``, ``1.0e5`` and ``-.5`` load as
    strings there. This loader adds the YAML 1.2 core-schema float forms
    ``[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?`` (less the plain
    integers, which stay ints) and ``.inf``/``.nan``; ``1e6`` is the float
    1000000.0, as YAML 1.2 says.

    Everything else stays as ``SafeLoader`` reads it today, YAML 1.1 forms
    included: ints (``1_000`` is 1000, ``0x1F`` is 31, ``010`` is 8),
    floats with underscores (``1_000.5``), booleans (``yes``/``no``/``on``/
    ``off`` are booleans; no field takes such a word as a string, so this
    causes no trouble), null and timestamps. The resolver is added to this
    subclass only; ``yaml.SafeLoader`` itself is left unchanged.
    """


#: YAML 1.2 core-schema floats, less the digit-only strings (the int resolver keeps those).
_YAML12_FLOAT = re.compile(
    r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+\.[0-9]*)(?:[eE][-+]?[0-9]+)?
                               |[-+]?[0-9]+[eE][-+]?[0-9]+
                               |[-+]?\.(?:inf|Inf|INF)
                               |\.(?:nan|NaN|NAN))$""",
    re.X,
)
ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+0123456789."))


def load_yaml(text: str | bytes) -> object:
    """Parse YAML text with :class:`ConfigLoader` (YAML 1.2 floats); raises ``yaml.YAMLError``."""
    return yaml.load(text, Loader=ConfigLoader)  # noqa: S506 -- ConfigLoader is a SafeLoader


def read_yaml(path) -> object:
    """Parse a YAML file; an unreadable or malformed file is a :class:`ConfigError` naming it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            "",
            str(path),
            f"the file cannot be read ({exc.__class__.__name__}: {getattr(exc, 'strerror', None) or exc})",
            str(path),
        ) from None
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError("", "<malformed YAML>", f"the file is not valid YAML{where}: {problem}", str(path)) from None


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def jsonable(x, *, skip_private: bool = False):
    """``x`` as plain JSON values (what ``json.dumps(..., allow_nan=False)`` accepts), recursively.

    The one rule for every JSON output of mixed_coord:

    - non-finite floats (JSON has none): ``inf`` -> ``"inf"``, ``-inf`` -> ``"-inf"``, ``nan`` -> ``None``
      (JSON ``null``: no value, as :func:`mixed_coord.core.metrics.summarize` writes it);
    - numpy scalars -> the Python ``bool`` / ``int`` / ``float`` (then the rule above), numpy arrays -> nested
      lists (anything with ``.tolist()`` is converted through it);
    - tuples -> lists; dataclass instances -> dicts of their fields;
    - dict keys -> strings; with ``skip_private``, entries whose key starts with ``_`` are left out at every
      depth (``mixed-coord analyze`` keeps its plotting series under such keys);
    - everything else is returned unchanged.
    """
    if isinstance(x, dict):
        return {
            str(k): jsonable(v, skip_private=skip_private)
            for k, v in x.items()
            if not (skip_private and str(k).startswith("_"))
        }
    if isinstance(x, (list, tuple)):
        return [jsonable(v, skip_private=skip_private) for v in x]
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)}, skip_private=skip_private)
    if isinstance(x, float):
        if math.isfinite(x):
            return float(x)
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if not isinstance(x, (bool, int, str)) and hasattr(x, "tolist"):
        return jsonable(x.tolist(), skip_private=skip_private)
    return x
