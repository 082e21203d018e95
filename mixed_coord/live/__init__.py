"""Live view: the graph's topics and recorded bags in Foxglove, over the Foxglove WebSocket protocol.

Two servers, both built on the foxglove-sdk package (the optional ``live``
extra: ``pip install 'mixed_coord[live]'``):

- :mod:`mixed_coord.live.bridge`: a process of its own next to a running
  graph (``mixed-coord launch SCENARIO --live``). An rclpy node discovers the
  graph's topics, advertises each as a Foxglove channel, and subscribes to a
  topic (raw, best effort, keep last few) only while a Foxglove client is
  subscribed to its channel, forwarding the CDR bytes as they are;
- :mod:`mixed_coord.live.player`: a bag played back (``mixed-coord view
  BAG``) with the Foxglove app's playback controls (play, pause, seek,
  speed), no rclpy.

Every channel carries ROS 2 CDR (``message_encoding`` ``cdr``) with a
``ros2msg`` schema: the type's ``.msg`` text followed by each dependency's,
as rosbag2 stores it in MCAP (:func:`mixed_coord.live.schemas.ros2msg_schema`
for the live graph, the bag's own schema records for a bag). Servers bind to
127.0.0.1 unless told otherwise.

This module imports neither foxglove nor rclpy; :func:`require_foxglove`
turns a missing foxglove-sdk into one :class:`LiveUnavailable` (exit status 2).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ..core.errors import ConfigError

#: the setup.py extra that brings foxglove-sdk
EXTRA = "live"
PACKAGE = "foxglove-sdk"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: the line a live server prints once it listens (then its JSON info: url, host, port, pid)
LIVE_LINE = "MIXED_COORD_LIVE "


class LiveUnavailable(ConfigError):
    """An option or command that needs foxglove-sdk, which is not installed (exit status 2, one line)."""

    def __init__(self, what: str):
        super().__init__(what, None, f"needs the optional package {PACKAGE}")

    def _compose(self) -> str:
        return (
            f"{self.field} needs the optional package {PACKAGE}, which is not installed: "
            f"pip install 'mixed_coord[{EXTRA}]' (or pip install {PACKAGE})"
        )


def require_foxglove(what: str):
    """Import and return the ``foxglove`` module; :class:`LiveUnavailable` naming ``what`` if it is missing."""
    try:
        import foxglove
    except ImportError:
        raise LiveUnavailable(what) from None
    return foxglove


def port_type(text: str) -> int:
    """argparse ``type=`` of ``--port``: a TCP port 0..65535 (0: any free port, printed once listening)."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}: must be a TCP port in 0..65535 (0: any free one)")
    return port


def add_server_arguments(p, what: str) -> None:
    """``--host`` and ``--port`` of a live server (``what`` names it in the help)."""
    p.add_argument(
        "--port",
        type=port_type,
        default=None,
        metavar="PORT",
        help=f"TCP port of {what} (default {DEFAULT_PORT}; 0: any free port, printed once listening)",
    )
    p.add_argument(
        "--host",
        default=None,
        metavar="ADDR",
        help=f"address {what} binds to (default {DEFAULT_HOST}: this machine only; 0.0.0.0: every "
        "interface, reachable from other machines)",
    )


def ws_url(host: str, port: int) -> str:
    """``ws://HOST:PORT`` (an IPv6 address in brackets)."""
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def server_info(server, host: str, **extra) -> dict:
    """What a started server tells its user and the tests: url, host, port, pid, and ``extra``."""
    return {"url": ws_url(host, server.port), "host": host, "port": int(server.port), "pid": os.getpid(), **extra}


def announce(info: dict, info_file: Path | None, echo: bool = True) -> None:
    """Write ``info`` as JSON to ``info_file`` (if given) and, with ``echo``, print it after :data:`LIVE_LINE`."""
    from ..core.io import atomic_write_text

    text = json.dumps(info)
    if info_file is not None:
        atomic_write_text(Path(info_file), text + "\n")
    if echo:
        print(LIVE_LINE + text, flush=True)


def layout_path() -> Path | None:
    """``config/foxglove-layout.json`` (source tree or installed share folder), or None if not found."""
    try:
        from ..core.resources import config_dir

        p = Path(config_dir()) / "foxglove-layout.json"
    except Exception:  # noqa: BLE001 - only a hint for the user
        return None
    return p if p.is_file() else None
