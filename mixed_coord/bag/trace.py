"""Measured per-link delays of a recorded run, as a trace a scenario can replay.

Each delivery on ``/robot_<i>/neighbour_errors`` names the sender j and the
sample k it carries; its delay is the bag's log time of that delivery minus
the log time of sender j's ``/robot_<j>/tracking_error`` for sample k (both
stamped by the one recorder, so no clocks need to agree). Only the first
delivery of each (link, sample) counts: a value held and repeated later is
not a new message. The trace file is YAML::

    delays_s: [...]            # every link pooled, in delivery order
    links: {"2<-1": [...], ...} # per directed link (receiver <- sender, 1-based)
    source: BAG

and a scenario replays it with ``communication.jitter: {kind: trace, file:
FILE}`` (with ``tau_s: 0``: the trace holds whole delays).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import ConfigError
from ..core.topics import ROBOT_NS_PREFIX
from .reader import open_bag


def delay_trace(path) -> dict:
    """Per-link measured delays (s) of a bag; see the module docstring.

    Returns
    -------
    dict
        ``delays_s`` (list, pooled), ``links`` ({"i<-j": list}), ``count``,
        ``median_s``, ``p95_s``, ``max_s``, ``source``.
    """
    sent: dict = {}
    first: dict = {}
    order = []
    for msg in open_bag(path):
        name = msg.topic.rsplit("/", 1)[-1]
        if not msg.topic.startswith(ROBOT_NS_PREFIX):
            continue
        o = msg.message
        if name == "tracking_error":
            sent.setdefault((int(o.robot_id), int(o.sample_index)), msg.log_time_ns)
        elif name == "neighbour_errors":
            for x in o.errors:
                key = (int(o.receiver), int(x.robot_id), int(x.sample_index))
                if key not in first:
                    first[key] = msg.log_time_ns
                    order.append(key)
    links: dict = {}
    pooled = []
    for key in order:
        r, j, k = key
        t0 = sent.get((j, k))
        if t0 is None:
            continue
        d = max(0.0, (first[key] - t0) / 1e9)
        links.setdefault(f"{r}<-{j}", []).append(d)
        pooled.append(d)
    if not pooled:
        raise ConfigError(
            "BAG", str(path), "holds no neighbour-error delivery whose sent sample is recorded: no delays to measure"
        )
    arr = np.asarray(pooled)
    return {
        "delays_s": pooled,
        "links": dict(sorted(links.items())),
        "count": len(pooled),
        "median_s": float(np.median(arr)),
        "p95_s": float(np.percentile(arr, 95)),
        "max_s": float(arr.max()),
        "source": str(Path(path)),
    }


def write_trace(trace: dict, out) -> Path:
    """Write a trace as YAML atomically."""
    import yaml

    from ..core.io import atomic_write_text

    body = {"delays_s": trace["delays_s"], "links": trace["links"], "source": trace["source"]}
    out = Path(out)
    atomic_write_text(out, yaml.safe_dump(body, sort_keys=False, default_flow_style=True, width=100))
    return out
