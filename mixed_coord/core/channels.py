"""Channels as real networks are: per-link delay, jitter, loss, reordering, and what a receiver does with old data.

Every link (receiver i <- sender j, in topology order) carries each sample k
of its sender's shared error with a delay τ_ij + J_k (J drawn from the
link's jitter model) or loses it (the link's loss model). A message's delay
becomes whole samples with the delay line's rule, d = ⌈delay / Ts⌉
(:func:`~mixed_coord.core.delay.delay_samples`), so message k arrives at
sample ``arrival[link, k] = k + d`` (``-1``: lost). Without reordering a link
is FIFO: no message overtakes an earlier one (its arrival is raised to the
latest earlier arrival). A receiver holds the newest-by-sample value that has
arrived (the :class:`~mixed_coord.core.delay.Inbox` rule), so at sample n it
holds the value of sample ``src[link, n]`` = max{k : arrival[link, k] <= n}.

Randomness is seeded and reproducible: link l gets child l of
``numpy.random.SeedSequence(seed).spawn(L)``, which spawns two generators,
one for the jitter draws and one for the loss process, each consuming one draw
per sample in sample order. The in-process engines and the delay-relay node
compute the same :class:`Realisation` from the scenario, so identical seeds
give identical deliveries in both.

Stale-data policies (``communication.stale.policy``), applied by the receiver
to the value it holds at n, sampled at src:

- ``hold``: use it whatever its age (the paper's semantics);
- ``drop-after-age``: no term from that neighbour once n − src exceeds
  ``max_age_s`` (in whole samples, ⌊max_age_s / Ts⌋);
- ``predict``: assume the neighbour has moved exactly as its reference since
  the sample: a world-frame error is unchanged, a body-frame error (a
  unicycle sharing as measured) turns by −(θ_r,j(n) − θ_r,j(src)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .errors import ConfigError, quote
from .schema import check_keys, choice, join, number

JITTER_KINDS = ("none", "uniform", "shifted-exponential", "trace")
LOSS_KINDS = ("none", "bernoulli", "gilbert-elliott")
STALE_POLICIES = ("hold", "drop-after-age", "predict")
TRACE_ORDERS = ("sample", "replay")


@dataclass(frozen=True)
class Jitter:
    """Extra delay J ≥ 0 added to a link's constant delay, drawn per message.

    ``uniform``: J ~ U[0, max_s]; ``shifted-exponential``: J = shift_s + Exp(mean_s);
    ``trace``: J taken from ``delays_s`` (measured delays), drawn at random
    (``order: sample``) or in order from a seeded random start, cycling
    (``order: replay``); with ``per_link: true`` and a trace file, each link
    uses the delays measured on it (``per_link_s``: (("i<-j", delays), ...)).
    """

    kind: str = "none"
    max_s: float = 0.0
    shift_s: float = 0.0
    mean_s: float = 0.0
    delays_s: tuple = ()
    order: str = "sample"
    per_link_s: tuple = ()

    def for_link(self, key: str, field: str) -> Jitter:
        """This jitter on link ``key`` ("i<-j", 1-based): its own measured delays with ``per_link``."""
        if not self.per_link_s:
            return self
        table = dict(self.per_link_s)
        if key not in table:
            raise ConfigError(
                field, key, f"the trace file has no delays for link {key} (it has: {', '.join(sorted(table))})"
            )
        return Jitter(self.kind, delays_s=table[key], order=self.order)

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.kind == "none":
            return np.zeros(n)
        if self.kind == "uniform":
            return rng.uniform(0.0, self.max_s, n)
        if self.kind == "shifted-exponential":
            return self.shift_s + (rng.exponential(self.mean_s, n) if self.mean_s > 0 else np.zeros(n))
        tr = np.asarray(self.delays_s, float)
        if self.order == "sample":
            return tr[rng.integers(0, tr.size, n)]
        start = int(rng.integers(0, tr.size))
        return tr[(start + np.arange(n)) % tr.size]


@dataclass(frozen=True)
class Loss:
    """Message loss: ``bernoulli`` (each message lost with probability p) or
    ``gilbert-elliott`` (a two-state Markov chain over messages starting in the
    good state: good -> bad with p_good_bad, bad -> good with p_bad_good; a
    message is lost with loss_good in the good state and loss_bad in the bad one)."""

    kind: str = "none"
    p: float = 0.0
    p_good_bad: float = 0.0
    p_bad_good: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) bool: message k is lost."""
        if self.kind == "none":
            return np.zeros(n, bool)
        if self.kind == "bernoulli":
            return rng.random(n) < self.p
        u_state = rng.random(n)
        u_loss = rng.random(n)
        lost = np.zeros(n, bool)
        bad = False
        for k in range(n):
            # The state of message k is decided first (transition from message k-1's state), then its loss.
            if k > 0:
                bad = (u_state[k] >= self.p_bad_good) if bad else (u_state[k] < self.p_good_bad)
            lost[k] = u_loss[k] < (self.loss_bad if bad else self.loss_good)
        return lost

    @property
    def mean_loss(self) -> float:
        """Long-run share of messages lost."""
        if self.kind == "none":
            return 0.0
        if self.kind == "bernoulli":
            return self.p
        tot = self.p_good_bad + self.p_bad_good
        pi_bad = self.p_good_bad / tot if tot > 0 else 0.0
        return (1 - pi_bad) * self.loss_good + pi_bad * self.loss_bad


@dataclass(frozen=True)
class LinkChannel:
    """One directed link's channel: constant delay tau_s, jitter and loss."""

    tau_s: float
    jitter: Jitter = Jitter()
    loss: Loss = Loss()

    @property
    def random(self) -> bool:
        return self.jitter.kind != "none" or self.loss.kind != "none"


@dataclass(frozen=True)
class Realisation:
    """One seeded realisation of every link over a run.

    Attributes
    ----------
    arrival : ndarray of int64, shape (L, N)
        Sample at which message k (sampled at k) of each link is usable; -1: lost.
    src : ndarray of int64, shape (L, N)
        Sample whose value the receiver holds at n (-1: nothing has arrived yet).
    """

    arrival: np.ndarray
    src: np.ndarray

    @property
    def max_delay(self) -> int:
        """Largest delay of a delivered message, in samples."""
        ok = self.arrival >= 0
        if not ok.any():
            return 0
        k = np.broadcast_to(np.arange(self.arrival.shape[1]), self.arrival.shape)
        return int((self.arrival - k)[ok].max())


def delays_to_samples(delay_s: np.ndarray, ts_s: float, rel_tol: float = 1e-9) -> np.ndarray:
    """Vectorised :func:`~mixed_coord.core.delay.delay_samples`: ⌈delay / Ts⌉, robust to rounding, 0 for 0."""
    r = np.asarray(delay_s, float) / ts_s
    n = np.round(r)
    near = (n >= 1) & (np.abs(r - n) <= rel_tol * n)
    d = np.where(near, n, np.maximum(1.0, np.ceil(r)))
    return np.where(np.asarray(delay_s) == 0.0, 0, d).astype(np.int64)


def held_source(arrival: np.ndarray, n_samples: int) -> np.ndarray:
    """src[l, n] = max{k : arrival[l, k] <= n} (-1 if none), for n = 0 .. n_samples-1."""
    L, N = arrival.shape
    best = np.full((L, n_samples), -1, dtype=np.int64)
    ks = np.broadcast_to(np.arange(N, dtype=np.int64), (L, N))
    ok = (arrival >= 0) & (arrival < n_samples)
    rows = np.broadcast_to(np.arange(L)[:, None], (L, N))[ok]
    np.maximum.at(best, (rows, arrival[ok]), ks[ok])
    return np.maximum.accumulate(best, axis=1)


@dataclass(frozen=True)
class Channels:
    """Every link's channel, the reordering rule, the seed and the stale-data policy.

    Attributes
    ----------
    links : tuple of LinkChannel
        One per topology link, in topology order.
    reordering : bool
        Whether a later message may overtake an earlier one on a link.
    seed : int
    stale_policy : {'hold', 'drop-after-age', 'predict'}
    max_age_s : float or None
        For ``drop-after-age``.
    """

    links: tuple
    reordering: bool = True
    seed: int = 0
    stale_policy: str = "hold"
    max_age_s: float | None = None
    ts_s: float = field(default=0.01, repr=False)
    steps: int = field(default=0, repr=False)

    @cached_property
    def random(self) -> bool:
        """Whether any link has jitter or loss (otherwise deliveries follow the constant delays); found once."""
        return any(lc.random for lc in self.links)

    @property
    def max_age_samples(self) -> int | None:
        if self.stale_policy != "drop-after-age":
            return None
        return int(math.floor(self.max_age_s / self.ts_s + 1e-9))

    @cached_property
    def realisation(self) -> Realisation:
        """The seeded realisation over samples 0 .. steps-1 (messages sent at those samples)."""
        N = self.steps
        L = len(self.links)
        arrival = np.empty((L, N), dtype=np.int64)
        children = np.random.SeedSequence(self.seed).spawn(L) if L else []
        k = np.arange(N, dtype=np.int64)
        for l, (lc, child) in enumerate(zip(self.links, children)):
            s_jit, s_loss = child.spawn(2)
            delay = lc.tau_s + lc.jitter.draw(np.random.default_rng(s_jit), N)
            arr = k + delays_to_samples(delay, self.ts_s)
            lost = lc.loss.draw(np.random.default_rng(s_loss), N)
            if not self.reordering:
                held = np.where(lost, -1, arr)
                arr = np.maximum.accumulate(held)
            arrival[l] = np.where(lost, -1, arr)
        return Realisation(arrival, held_source(arrival, N))


# ---------------------------------------------------------------- parsing


def parse_jitter(cfg: Any, field: str, base_dir=None) -> Jitter:
    if cfg is None or cfg == "none":
        return Jitter()
    if not isinstance(cfg, dict):
        raise ConfigError(field, cfg, "must be null or a mapping {kind: uniform|shifted-exponential|trace, ...}")
    kind = choice(cfg.get("kind"), join(field, "kind"), JITTER_KINDS)
    if kind == "none":
        check_keys(cfg, ("kind",), field)
        return Jitter()
    if kind == "uniform":
        check_keys(cfg, ("kind", "max_s"), field, required=("kind", "max_s"))
        return Jitter(kind, max_s=number(cfg["max_s"], join(field, "max_s"), nonneg=True))
    if kind == "shifted-exponential":
        check_keys(cfg, ("kind", "shift_s", "mean_s"), field, required=("kind", "mean_s"))
        return Jitter(
            kind,
            shift_s=number(cfg.get("shift_s", 0.0), join(field, "shift_s"), nonneg=True),
            mean_s=number(cfg["mean_s"], join(field, "mean_s"), nonneg=True),
        )
    check_keys(cfg, ("kind", "delays_s", "file", "order", "per_link"), field, required=("kind",))
    if ("delays_s" in cfg) == ("file" in cfg):
        raise ConfigError(
            field,
            cfg,
            "a trace needs exactly one of delays_s (a list of delays in s) "
            "or file (a trace file written by `mixed-coord bag trace`)",
        )
    per_link = cfg.get("per_link", False)
    if not isinstance(per_link, bool) or (per_link and "file" not in cfg):
        raise ConfigError(join(field, "per_link"), per_link, "must be true or false; true needs a trace file")
    links = ()
    if "file" in cfg:
        delays, table = load_trace_file(cfg["file"], join(field, "file"), base_dir)
        if per_link:
            links = tuple((k, tuple(v)) for k, v in sorted(table.items()))
    else:
        delays = cfg["delays_s"]
        if not isinstance(delays, (list, tuple)) or not delays:
            raise ConfigError(join(field, "delays_s"), delays, "must be a non-empty list of delays in s")
        delays = [number(v, join(join(field, "delays_s"), i), nonneg=True) for i, v in enumerate(delays)]
    order = choice(cfg.get("order", "sample"), join(field, "order"), TRACE_ORDERS)
    return Jitter(kind, delays_s=tuple(float(v) for v in delays), order=order, per_link_s=links)


def load_trace_file(path, field: str, base_dir=None) -> tuple[list, dict]:
    """(pooled delays, {"i<-j": delays}) in s from a trace file (``mixed-coord bag trace``): YAML with
    ``delays_s: [...]`` (all links pooled) and optionally ``links: {"i<-j": [...]}``."""
    from pathlib import Path

    from .io import read_yaml

    p = Path(str(path))
    if not p.is_absolute() and base_dir is not None and (Path(base_dir) / p).is_file():
        p = Path(base_dir) / p
    if not p.is_file():
        raise ConfigError(field, str(path), "no such trace file")
    raw = read_yaml(p)
    if not isinstance(raw, dict) or "delays_s" not in raw:
        raise ConfigError(field, str(path), "a trace file is YAML with a non-empty list delays_s (seconds)")
    d = raw["delays_s"]
    if not isinstance(d, list) or not d:
        raise ConfigError(field, str(path), "its delays_s must be a non-empty list of delays in s")
    pooled = [number(v, f"{field}: delays_s[{i}]", nonneg=True) for i, v in enumerate(d)]
    links = raw.get("links") or {}
    if not isinstance(links, dict) or not all(isinstance(v, list) and v for v in links.values()):
        raise ConfigError(field, str(path), "its links must map 'i<-j' to non-empty lists of delays in s")
    table = {
        str(k): [number(x, f"{field}: links[{k}][{i}]", nonneg=True) for i, x in enumerate(v)] for k, v in links.items()
    }
    return pooled, table


def parse_loss(cfg: Any, field: str) -> Loss:
    if cfg is None or cfg == "none":
        return Loss()
    if not isinstance(cfg, dict):
        raise ConfigError(field, cfg, "must be null or a mapping {kind: bernoulli|gilbert-elliott, ...}")
    kind = choice(cfg.get("kind"), join(field, "kind"), LOSS_KINDS)

    def prob(key, default=None):
        v = cfg.get(key, default)
        x = number(v, join(field, key), nonneg=True)
        if x > 1:
            raise ConfigError(join(field, key), v, "must be a probability in [0, 1]")
        return x

    if kind == "none":
        check_keys(cfg, ("kind",), field)
        return Loss()
    if kind == "bernoulli":
        check_keys(cfg, ("kind", "p"), field, required=("kind", "p"))
        return Loss(kind, p=prob("p"))
    keys = ("kind", "p_good_bad", "p_bad_good", "loss_good", "loss_bad")
    check_keys(cfg, keys, field, required=("kind", "p_good_bad", "p_bad_good"))
    return Loss(
        kind,
        p_good_bad=prob("p_good_bad"),
        p_bad_good=prob("p_bad_good"),
        loss_good=prob("loss_good", 0.0),
        loss_bad=prob("loss_bad", 1.0),
    )


def parse_stale(cfg: Any, ts_s: float) -> tuple[str, float | None]:
    field = "communication.stale"
    if cfg is None:
        return "hold", None
    if not isinstance(cfg, dict):
        raise ConfigError(field, cfg, "must be a mapping {policy: hold|drop-after-age|predict, max_age_s: s}")
    check_keys(cfg, ("policy", "max_age_s"), field)
    policy = choice(cfg.get("policy", "hold"), join(field, "policy"), STALE_POLICIES)
    age = cfg.get("max_age_s")
    if policy == "drop-after-age":
        if age is None:
            raise ConfigError(join(field, "max_age_s"), age, "drop-after-age needs max_age_s (s, >= 0)")
        return policy, number(age, join(field, "max_age_s"), nonneg=True)
    if age is not None:
        raise ConfigError(
            join(field, "max_age_s"), age, f"is only used by policy drop-after-age (policy is {quote(policy)})"
        )
    return policy, None
