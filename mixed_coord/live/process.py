"""``launch --live``: the live bridge as a process next to the graph's nodes (no rclpy, no foxglove here).

The bridge (:mod:`mixed_coord.live.bridge`) runs as one more process in the
graph's environment (ROS domain, discovery profile), started before the
nodes, so a Foxglove client can connect before the run begins, and stopped
after them (SIGINT, then SIGTERM, then SIGKILL, as every node). Its output is
``logs/foxglove_live.log``; once it listens it writes ``live.json`` (url,
host, port, pid) into the launch's folder.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..core.errors import ConfigError
from . import DEFAULT_HOST, DEFAULT_PORT, layout_path, require_foxglove

BRIDGE_NAME = "foxglove_live"
#: how long the bridge may take to listen (its imports: rclpy, foxglove)
UP_TIMEOUT_S = 30.0
INFO_FILE = "live.json"


def check_live_options(args) -> None:
    """``--port`` / ``--host`` only with ``--live``; ``--live`` needs foxglove-sdk (one line, exit 2)."""
    if not args.live:
        opt = "--port" if args.port is not None else "--host"
        raise ConfigError(
            opt,
            args.port if opt == "--port" else args.host,
            "sets the live view's server: give it together with --live",
            opt,
        )
    require_foxglove("--live")


class LiveBridge:
    """The running bridge process: :attr:`info` (url, host, port, pid), :meth:`stop`."""

    def __init__(self, node, info: dict):
        self.node, self.info = node, info

    def stop(self) -> None:
        """Stop the bridge (after the graph's nodes) and say what it forwarded."""
        rc = self.node.stop()
        stats = self.node.stats() or {}
        sent = stats.get("forwarded") or {}
        n = sum(sent.values())
        print(
            f"live view: stopped (exit status {rc}); {n} messages forwarded on "
            f"{sum(1 for v in sent.values() if v)} topics",
            file=sys.stderr,
            flush=True,
        )


def start_bridge(out: Path, env: dict, args) -> LiveBridge:
    """Start the bridge for a launch writing into ``out`` and wait until it listens.

    Raises
    ------
    ConfigError
        It cannot listen (port in use, bad address) or did not start in time; it is stopped.
    """
    from ..nodes.processes import NodeProcess

    host = args.host or DEFAULT_HOST
    port = DEFAULT_PORT if args.port is None else args.port
    info_path = Path(out) / INFO_FILE
    info_path.unlink(missing_ok=True)
    argv = [
        sys.executable,
        "-m",
        "mixed_coord.live.bridge",
        "--host",
        host,
        "--port",
        str(port),
        "--info-file",
        str(info_path),
    ]
    if getattr(args, "namespace", None):
        argv += ["--namespace", args.namespace]
    node = NodeProcess(BRIDGE_NAME, argv, Path(out) / "logs" / f"{BRIDGE_NAME}.log").start(env)
    try:
        deadline = time.monotonic() + UP_TIMEOUT_S
        while not info_path.is_file() and node.running() and time.monotonic() < deadline:
            time.sleep(0.05)
        if not info_path.is_file():
            why = _error_line(node.log_path) if not node.running() else None
            raise ConfigError(
                "--port" if why else "--live",
                f"{host}:{port}",
                why or f"the live bridge did not start listening within {UP_TIMEOUT_S:g} s (see {node.log_path})",
            )
        info = json.loads(info_path.read_text())
    except BaseException:
        node.stop()
        raise
    layout = layout_path()
    print(
        f"live view: {info['url']} (in Foxglove: Open connection > Foxglove WebSocket > {info['url']}"
        + (f"; layout: import {layout}" if layout else "")
        + f"); log {node.log_path}",
        file=sys.stderr,
        flush=True,
    )
    return LiveBridge(node, info)


def _error_line(log_path: Path) -> str:
    try:
        lines = log_path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        lines = []
    err = next((ln for ln in reversed(lines) if ln.startswith("error: ")), None)
    if err:
        return err[len("error: ") :]
    return "the live bridge exited before listening: " + (lines[-1] if lines else f"see {log_path}")
