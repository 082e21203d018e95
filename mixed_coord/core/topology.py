"""Communication topologies: who shares errors with whom, with which coupling gains.

A topology is a set of directed links (receiver i uses sender j's error) with
per-link gains k_x^{ij}, k_y^{ij}. Undirected edges give both directions the
same gains, the theorems' condition k^{ij} = k^{ji}; asymmetric gains are
refused unless the file says ``allow_asymmetric: true``.

File format (YAML, robots numbered from 1)::

    schema_version: 1
    name: ring
    robots: 4
    edges:                       # undirected
      - [1, 2]
      - {between: [2, 3], k_x: 0.06, k_y: 10.0}
    links:                       # optional, directed: 'to' uses the error of 'from'
      - {to: 4, from: 3, k_x: 0.06, k_y: 10.0}
    allow_asymmetric: false

Edges without gains take the scenario's ``coupling.k_x`` / ``coupling.k_y``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path as FsPath

import numpy as np

from .errors import ConfigError, quote
from .registry import Registry
from .schema import check_keys, join, number

TOPOLOGIES: Registry = Registry("topology")

TOPOLOGY_SCHEMA_VERSION = 1


class AsymmetricGainsWarning(UserWarning):
    """Coupling gains are not symmetric: Theorem 1's condition k^{ij} = k^{ji} does not hold."""


@TOPOLOGIES.register("complete")
def complete(m: int):
    """Every pair of robots communicates."""
    return [(i, j) for i in range(1, m + 1) for j in range(i + 1, m + 1)]


@TOPOLOGIES.register("path")
def path(m: int):
    """1-2, 2-3, ..., (m-1)-m."""
    return [(i, i + 1) for i in range(1, m)]


@TOPOLOGIES.register("ring")
def ring(m: int):
    """The path plus m-1 (for m >= 3)."""
    return path(m) + ([(1, m)] if m >= 3 else [])


@TOPOLOGIES.register("star")
def star(m: int):
    """Robot 1 talks to everyone: 1-2, 1-3, ..., 1-m."""
    return [(1, j) for j in range(2, m + 1)]


@TOPOLOGIES.register("pairs")
def pairs(m: int):
    """1-2, 3-4, ... (an odd last robot stays alone)."""
    return [(i, i + 1) for i in range(1, m, 2)]


@TOPOLOGIES.register("cross-pairs")
def cross_pairs(m: int):
    """i - (i + m/2) for i <= m/2 (m = 4: 1-3, 2-4); needs an even m."""
    if m % 2:
        raise ConfigError("communication.topology", "cross-pairs", f"needs an even number of robots, not {m}")
    h = m // 2
    return [(i, i + h) for i in range(1, h + 1)]


@TOPOLOGIES.register("none")
def no_links(m: int):
    """No communication."""
    return []


#: The spec's topology ids (paper Table 1).
PAPER_TOPOLOGY_IDS = {"complete": 1, "path": 2, "ring": 3, "star": 4, "pairs": 5, "cross-pairs": 6, "none": 7}


@dataclass(frozen=True)
class Topology:
    """Directed links with gains.

    Attributes
    ----------
    name : str
    size : int
        Number of robots m.
    links : tuple of (receiver, sender)
        0-based, sorted by receiver then sender.
    gains : tuple of (k_x, k_y)
        One pair per link.
    allow_asymmetric : bool
    """

    name: str
    size: int
    links: tuple
    gains: tuple
    allow_asymmetric: bool = False

    @cached_property
    def _neighbour_lists(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in range(self.size)]
        for r, s in self.links:  # links are sorted, so each list is ascending
            out[r].append(s)
        return out

    @cached_property
    def _link_indices(self) -> dict:
        return {lk: n for n, lk in enumerate(self.links)}

    def neighbours(self, i: int) -> list[int]:
        """Senders whose errors robot ``i`` (0-based) uses, ascending (O(degree))."""
        return list(self._neighbour_lists[i])

    def link_index(self, receiver: int, sender: int) -> int:
        """Position of the link (receiver, sender) in ``links`` (O(1)); KeyError if absent."""
        return self._link_indices[(receiver, sender)]

    def gain_matrices(self):
        """K_x, K_y as (m, m) arrays, entry [i, j] the gain robot i applies to j's error."""
        kx = np.zeros((self.size, self.size))
        ky = np.zeros((self.size, self.size))
        for (r, s), (gx, gy) in zip(self.links, self.gains):
            kx[r, s], ky[r, s] = gx, gy
        return kx, ky

    @property
    def is_symmetric(self) -> bool:
        kx, ky = self.gain_matrices()
        return bool(np.array_equal(kx, kx.T) and np.array_equal(ky, ky.T))

    def edges(self) -> list[tuple[int, int]]:
        """Undirected pairs (i < j, 0-based) with a link in at least one direction."""
        return sorted({(min(r, s), max(r, s)) for r, s in self.links})

    def to_dict(self) -> dict:
        """Plain mapping in the file format (1-based), every gain explicit."""
        out_edges, out_links = [], []
        lk = dict(zip(self.links, self.gains))
        for i, j in self.edges():
            a, b = lk.get((i, j)), lk.get((j, i))
            if a is not None and a == b:
                out_edges.append({"between": [i + 1, j + 1], "k_x": a[0], "k_y": a[1]})
            else:
                for (r, s), g in (((i, j), a), ((j, i), b)):
                    if g is not None:
                        out_links.append({"to": r + 1, "from": s + 1, "k_x": g[0], "k_y": g[1]})
        d = {"name": self.name, "robots": self.size, "edges": out_edges}
        if out_links:
            d["links"] = out_links
        if self.allow_asymmetric:
            d["allow_asymmetric"] = True
        return d


def _robot(value, field, m):
    r = number(value, field, integer=True)
    if not 1 <= r <= m:
        raise ConfigError(field, value, f"must name a robot 1..{m}")
    return r - 1


def topology_from_dict(
    cfg, default_gains: tuple[float, float], m: int | None = None, field: str = "topology", source: str | None = None
) -> Topology:
    """Validate a topology mapping (file format above) and build a :class:`Topology`.

    Parameters
    ----------
    cfg : dict
    default_gains : (k_x, k_y)
        Gains of edges that give none.
    m : int, optional
        Expected number of robots (the scenario's); a mismatch is an error.
    """
    try:
        cfg = check_keys(
            cfg, ("schema_version", "name", "robots", "edges", "links", "allow_asymmetric"), field, required=("robots",)
        )
        if "schema_version" in cfg and cfg["schema_version"] != TOPOLOGY_SCHEMA_VERSION:
            raise ConfigError(
                join(field, "schema_version"),
                cfg["schema_version"],
                f"this version reads schema_version {TOPOLOGY_SCHEMA_VERSION}",
            )
        size = number(cfg["robots"], join(field, "robots"), integer=True, positive=True)
        if m is not None and size != m:
            raise ConfigError(join(field, "robots"), size, f"the scenario has {m} robots; the counts must match")
        allow = cfg.get("allow_asymmetric", False)
        if not isinstance(allow, bool):
            raise ConfigError(join(field, "allow_asymmetric"), allow, "must be true or false")
        links: dict[tuple[int, int], tuple[float, float]] = {}

        def gains_of(entry, f):
            gx = number(entry.get("k_x", default_gains[0]), join(f, "k_x"), nonneg=True)
            gy = number(entry.get("k_y", default_gains[1]), join(f, "k_y"), nonneg=True)
            return gx, gy

        def add(r, s, g, f):
            if r == s:
                raise ConfigError(f, [r + 1, s + 1], "self-loops are not allowed: an edge joins two different robots")
            if (r, s) in links:
                raise ConfigError(f, [r + 1, s + 1], "the same link is listed twice")
            links[(r, s)] = g

        edges = cfg.get("edges", []) or []
        if not isinstance(edges, list):
            raise ConfigError(join(field, "edges"), edges, "must be a list of [i, j] pairs or {between: [i, j], ...}")
        for n, e in enumerate(edges):
            f = join(join(field, "edges"), n)
            if isinstance(e, (list, tuple)):
                e = {"between": list(e)}
            e = check_keys(e, ("between", "k_x", "k_y"), f, required=("between",))
            pair = e["between"]
            if not isinstance(pair, (list, tuple)) or len(pair) != 2:
                raise ConfigError(join(f, "between"), pair, "must be two robot numbers [i, j]")
            i, j = _robot(pair[0], join(f, "between[0]"), size), _robot(pair[1], join(f, "between[1]"), size)
            g = gains_of(e, f)
            add(i, j, g, f)
            add(j, i, g, f)
        dlinks = cfg.get("links", []) or []
        if not isinstance(dlinks, list):
            raise ConfigError(join(field, "links"), dlinks, "must be a list of {to: i, from: j, k_x, k_y}")
        for n, e in enumerate(dlinks):
            f = join(join(field, "links"), n)
            e = check_keys(e, ("to", "from", "k_x", "k_y"), f, required=("to", "from"))
            add(_robot(e["to"], join(f, "to"), size), _robot(e["from"], join(f, "from"), size), gains_of(e, f), f)
        order = sorted(links)
        topo = Topology(str(cfg.get("name", "custom")), size, tuple(order), tuple(links[k] for k in order), allow)
        if not topo.is_symmetric:
            if not allow:
                kx, ky = topo.gain_matrices()
                bad = np.argwhere((kx != kx.T) | (ky != ky.T))[0]
                i, j = int(bad[0]), int(bad[1])
                raise ConfigError(
                    field,
                    topo.name,
                    f"coupling gains must be symmetric (k^ij = k^ji, Theorem 1): robots {i + 1} and "
                    f"{j + 1} have k_x {kx[i, j]} vs {kx[j, i]}, k_y {ky[i, j]} vs {ky[j, i]}; "
                    "set allow_asymmetric: true to run it anyway",
                )
            warnings.warn(
                f"topology {quote(topo.name)} has asymmetric coupling gains: Theorem 1 no longer applies",
                AsymmetricGainsWarning,
                stacklevel=2,
            )
        return topo
    except ConfigError as exc:
        raise (exc.with_source(source) if source else exc) from None


def generate(name: str, m: int, default_gains: tuple[float, float], field: str = "communication.topology") -> Topology:
    """A named topology for m robots with every edge carrying ``default_gains``."""
    gen = TOPOLOGIES.get(name, field)
    edges = gen(m)
    return topology_from_dict({"name": name, "robots": m, "edges": [list(e) for e in edges]}, default_gains, m, field)


def load_topology_file(path: FsPath, default_gains, m: int | None = None) -> Topology:
    """Read and validate a topology YAML file."""
    from .io import read_yaml

    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(
            "", data, "a topology file must be a YAML mapping, e.g. {robots: 4, edges: [[1, 2]]}", str(path)
        )
    return topology_from_dict(data, default_gains, m, "", str(path))
