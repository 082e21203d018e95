"""``mixed-coord view BAG``: play a bag in Foxglove, over a Foxglove WebSocket server with playback controls.

Serves ``ws://127.0.0.1:8765`` (``--host``, ``--port``) until Ctrl-C or
SIGTERM, then exits 0. In Foxglove: Open connection, Foxglove WebSocket,
that URL; the timeline plays, pauses, seeks and changes speed
(:mod:`mixed_coord.live.player`). Playback starts when Foxglove subscribes
to its first topic (``--paused``: wait for play) and stops at the end of the
bag (``--loop``: start again). Needs the optional foxglove-sdk package
(``pip install 'mixed_coord[live]'``); without it, or with a bag that cannot
be read, one line and exit status 2. Imports no rclpy.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from ..live import DEFAULT_HOST, DEFAULT_PORT, add_server_arguments, announce, layout_path, server_info
from .common import number_type


def add_arguments(p) -> None:
    p.add_argument("bag", metavar="BAG", help="a rosbag2 folder (metadata.yaml + .mcap) or an .mcap file")
    add_server_arguments(p, "the Foxglove WebSocket server")
    p.add_argument(
        "--speed",
        type=number_type("a finite speed factor > 0", strict=True),
        default=1.0,
        help="initial playback speed factor (default 1; Foxglove's speed control changes it)",
    )
    p.add_argument(
        "--loop",
        action="store_true",
        help="start again from the beginning at the end of the bag (default: stop there; play starts it again)",
    )
    p.add_argument(
        "--paused", action="store_true", help="do not start playing when Foxglove subscribes; wait for its play button"
    )
    p.add_argument(
        "--info-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the server's url, host, port and pid as JSON to FILE once it listens (for scripts)",
    )


def run(args) -> int:
    from ..core.errors import ConfigError
    from ..live import require_foxglove

    require_foxglove("mixed-coord view")
    from ..live.player import BagPlayer, serve

    host = args.host or DEFAULT_HOST
    port = DEFAULT_PORT if args.port is None else args.port
    player = BagPlayer(args.bag, speed=args.speed, loop=args.loop, autoplay=not args.paused)
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    def listening(server):
        info = server_info(
            server, host, bag=str(player.path), start_ns=player.start_ns, end_ns=player.end_ns, topics=player.topics
        )
        announce(info, args.info_file, echo=False)
        layout = layout_path()
        print(
            f"view: {player.path}: {sum(player.topics.values())} messages on {len(player.topics)} topics, "
            f"{(player.end_ns - player.start_ns) * 1e-9:.6g} s; serving {info['url']}\n"
            f"view: in Foxglove: Open connection > Foxglove WebSocket > {info['url']}"
            + (f"; layout: import {layout}" if layout else "")
            + "; Ctrl-C stops",
            file=sys.stderr,
            flush=True,
        )

    try:
        serve(player, host, port, stop=lambda: stop["signal"] is not None, on_listening=listening)
    except RuntimeError as exc:
        raise ConfigError(
            "--port" if args.port is not None or args.host is None else "--host",
            f"{host}:{port}",
            f"the server cannot listen there ({exc})",
        ) from None
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    print(f"view: stopped ({player.logged} messages sent)", file=sys.stderr)
    return 0
