"""The one result type of every run: in-process engines, the ROS graph and bags all give a Result."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.io import atomic_write_bytes

RESULT_SCHEMA_VERSION = 1

_ARRAYS = ("t", "q", "q_ref", "e", "inputs", "twists", "coupling", "received", "links")


@dataclass(frozen=True)
class Result:
    """Histories of one run (T samples, m robots, n_links directed links).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times (s); T = N + 1 for a completed run.
    q : ndarray, shape (T, m, 3)
        Poses (x, y, θ), world frame.
    q_ref : ndarray, shape (T, m, 3)
        Reference poses.
    e : ndarray, shape (T, m, 3)
        Tracking errors (body frame for unicycles, world frame for omni robots).
    inputs : ndarray, shape (T - 1, m, 3)
        Applied inputs: (v, ω, 0) for unicycles, (w1, w2, w3) for omni robots.
    twists : ndarray, shape (T - 1, m, 3)
        Body twists (u, s, r) held over each sample.
    coupling : ndarray, shape (T - 1, m, 2)
        Coupling terms (c_x, c_y).
    received : ndarray, shape (T - 1, n_links, 2)
        Neighbour errors each receiver held at each sample, NaN where nothing had arrived.
    links : ndarray of int, shape (n_links, 2)
        (receiver, sender), 0-based, matching ``received``.
    meta : dict
        ``scenario`` (the normalised scenario mapping), ``types``, ``status``
        ('completed' or 'diverged'), ``message``, ``engine``.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    e: np.ndarray
    inputs: np.ndarray
    twists: np.ndarray
    coupling: np.ndarray
    received: np.ndarray
    links: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        return self.q.shape[1]

    @property
    def completed(self) -> bool:
        return self.meta.get("status") == "completed"

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        meta = dict(self.meta, result_schema_version=RESULT_SCHEMA_VERSION)
        np.savez_compressed(buf, **{k: getattr(self, k) for k in _ARRAYS}, meta=np.array(json.dumps(meta)))
        return buf.getvalue()

    def save(self, path) -> Path:
        """Write the Result as a compressed .npz (atomically)."""
        path = Path(path)
        atomic_write_bytes(path, self.to_bytes())
        return path

    @classmethod
    def load(cls, path) -> Result:
        """Read a Result written by :meth:`save`; an unknown schema version is refused."""
        from ..core.errors import ConfigError

        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in _ARRAYS}
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError("", str(path), f"not a mixed_coord Result file ({exc})", str(path)) from None
        ver = meta.pop("result_schema_version", None)
        if ver != RESULT_SCHEMA_VERSION:
            raise ConfigError("result_schema_version", ver, f"this version reads {RESULT_SCHEMA_VERSION}", str(path))
        return cls(**arrays, meta=meta)

    def plot(self, out=None, **kwargs):
        """Trajectories, errors and pair distances (imports matplotlib lazily)."""
        from ..plotting import plot_result

        return plot_result(self, out=out, **kwargs)
