"""Starting and stopping the graph's node processes (no rclpy).

Every node runs in its own session (``start_new_session``: its own process
group, out of reach of the terminal's Ctrl-C, which the orchestrator
forwards instead), with stdout and stderr in one log file, and on Linux with
a parent-death signal (SIGTERM) so that even a killed orchestrator leaves no
node behind. :meth:`NodeProcess.stop` escalates SIGINT -> SIGTERM -> SIGKILL
with bounded waits, addressing the node's own process group by its pid.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..core.topics import STATS_PREFIX, UP_LINE

#: a node's exit status, one line per node on its process's stdout: ``MIXED_COORD_EXIT {"node", "status"}``
EXIT_PREFIX = "MIXED_COORD_EXIT "
#: (signal, seconds to wait for the exit after sending it)
STOP_SEQUENCE = ((signal.SIGINT, 3.0), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0))


def _parent_death_signal():  # pragma: no cover - runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@dataclass
class NodeProcess:
    """One process of the graph: its name, command line and log file; started by :meth:`start`.

    A process of one node is named after it; a container (:mod:`mixed_coord.nodes.container`) lists the nodes
    it hosts in ``members``.
    """

    name: str
    argv: list
    log_path: Path
    members: list = field(default_factory=list)
    proc: subprocess.Popen | None = field(default=None, repr=False)
    signals_sent: list = field(default_factory=list)
    _up: bool = field(default=False, repr=False)
    _up_scanned: int = field(default=0, repr=False)
    _up_tail: bytes = field(default=b"", repr=False)

    def start(self, env: dict) -> NodeProcess:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(
                self.argv,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                preexec_fn=_parent_death_signal if sys.platform.startswith("linux") else None,
            )
        return self

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    @property
    def returncode(self):
        return self.proc.poll() if self.proc else None

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _signal(self, sig) -> None:
        try:
            os.killpg(self.proc.pid, sig)  # the node's own group: its pid is the group id
        except (ProcessLookupError, PermissionError):
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass
        self.signals_sent.append(signal.Signals(sig).name)

    def stop(self, sequence=STOP_SEQUENCE):
        """Stop the node (if running) with escalating signals; returns its exit status."""
        if self.proc is None:
            return None
        for sig, wait_s in sequence:
            if self.proc.poll() is not None:
                break
            self._signal(sig)
            try:
                self.proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        if self.proc.poll() is None:  # pragma: no cover - SIGKILL cannot be refused
            self.proc.wait(timeout=5.0)
        return self.proc.returncode

    def is_up(self) -> bool:
        """Whether the node has printed :data:`UP_LINE` (it is built: participant and endpoints exist)."""
        if self._up:
            return True
        try:
            with open(self.log_path, "rb") as f:
                f.seek(self._up_scanned)
                chunk = f.read()
        except OSError:
            return False
        text = self._up_tail + chunk
        self._up = (UP_LINE + "\n").encode() in text
        self._up_scanned += len(chunk)
        self._up_tail = text[-len(UP_LINE) - 1 :]
        return self._up

    @property
    def node_names(self) -> list:
        """The ROS nodes of this process."""
        return list(self.members) or [self.name]

    def _lines(self, prefix: str) -> dict:
        """node name -> the last JSON document of its ``prefix`` lines in the log."""
        import json

        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return {}
        out = {}
        for line in text.splitlines():
            if line.startswith(prefix):
                try:
                    doc = json.loads(line[len(prefix) :])
                except ValueError:
                    continue
                name = doc.get("node_name", doc.get("node")) if isinstance(doc, dict) else None
                out[name if name in self.node_names else self.node_names[0]] = doc
        return out

    def stats(self, node: str | None = None) -> dict | None:
        """A node's final counters (its last ``MIXED_COORD_STATS`` line in the log; default: this process's
        first node), or None."""
        return self._lines(STATS_PREFIX).get(node or self.node_names[0])

    def node_status(self, node: str | None = None):
        """A node's exit status: what it reported (``MIXED_COORD_EXIT``), else the process's (None: running)."""
        doc = self._lines(EXIT_PREFIX).get(node or self.node_names[0])
        return int(doc["status"]) if doc is not None else self.returncode


def start_in_waves(nodes, env: dict, width: int, up_timeout_s: float, stop=lambda: False) -> None:
    """Start ``nodes`` in order with at most ``width`` of them starting at once: a node counts as starting
    until it prints :data:`UP_LINE`, exits, or ``up_timeout_s`` passes.

    Why: every node's start is CPU-bound (Python imports, the scenario, a DDS participant); dozens at
    once on a few cores make each take tens of seconds, and Fast DDS's shared-memory transport takes
    a port lock in /dev/shm with a 2 s timeout at participant creation, which under that load times out
    and leaves the participant hung ("Failed init_port ...: open_and_lock_file failed"). Bounding how
    many start together keeps each start short. ``stop()`` true stops starting more.
    """
    starting = []
    for n in nodes:
        while not stop():
            now = time.monotonic()
            starting = [(m, t) for m, t in starting if m.running() and not m.is_up() and now - t < up_timeout_s]
            if len(starting) < width:
                break
            time.sleep(0.02)
        if stop():
            return
        n.start(env)
        starting.append((n, time.monotonic()))


def wait_all(nodes, timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` for every node to exit by itself; True if they all did."""
    deadline = time.monotonic() + timeout_s
    while any(n.running() for n in nodes):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True


def stop_all(nodes, grace_s: float = 3.0) -> None:
    """Let the nodes finish by themselves for ``grace_s``, then stop the rest (all in parallel per step)."""
    wait_all(nodes, grace_s)
    for sig, wait_s in STOP_SEQUENCE:
        alive = [n for n in nodes if n.running()]
        if not alive:
            return
        for n in alive:
            n._signal(sig)
        wait_all(alive, wait_s)


def domain_in_use(domain: int) -> bool:
    """Whether a DDS participant seems to hold domain ``domain`` on this machine.

    The first participant of a domain binds the RTPS unicast discovery port
    7410 + 250 d (participant 0); if that port cannot be bound, the domain is taken.
    """
    port = 7410 + 250 * domain
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return True
    return False


def pick_domain(seed: int, low: int = 10, high: int = 100) -> int:
    """A ROS_DOMAIN_ID in [low, high) that looks free, starting from one derived from ``seed``."""
    span = high - low
    for n in range(span):
        d = low + (seed + n) % span
        if not domain_in_use(d):
            return d
    return low + seed % span
