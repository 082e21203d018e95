"""A bag on a Foxglove WebSocket server, with the Foxglove app's playback controls (no rclpy).

:class:`BagPlayer` reads a bag (a rosbag2 folder or an ``.mcap`` file, also
one whose writer was killed) through :mod:`mixed_coord.bag.reader`, and
advertises one channel per CDR topic with the bag's own schema record
(``ros2msg``, as the writer stored it) and its message encoding. The messages
are kept in memory (raw CDR, in log-time order), so a seek is a binary search.

Playback follows the bag's log times: message n is logged (with its log time)
once ``anchor_log + speed * (now - anchor_wall)`` has reached it. The server
advertises the bag's time range (``playback_time_range``: the Foxglove app
then shows a timeline and sends playback control requests) and the ``time``
capability (the current playback time, broadcast about 30 times a second
while playing). A control request is answered with the new playback state:

- play / pause: resume from, or stop at, the current playback time;
  play after the end starts again from the beginning;
- seek: jump to the requested time (clamped to the bag's range), ``did_seek``
  set so that the app clears its panels;
- speed: the requested factor, clamped to [:data:`MIN_SPEED`, :data:`MAX_SPEED`].

At the end of the bag playback stops (status Ended, broadcast), or with
``loop`` starts again from the beginning (a state with ``did_seek``). Unless
``autoplay`` is off, playback starts when the first client subscribes to a
channel, provided no control request came first (a client that has sent one
has taken control).
"""

from __future__ import annotations

import bisect
import threading
import time
from pathlib import Path

from ..bag.reader import bag_error, is_finished, open_bag, resolve_bag

MIN_SPEED, MAX_SPEED = 0.01, 100.0
#: time broadcasts while playing (Hz)
TIME_RATE_HZ = 30.0
#: most messages logged by one :meth:`BagPlayer.step` (keeps control requests responsive)
BATCH = 2000
#: longest sleep between steps (s)
IDLE_S = 0.05


def bag_channels(path) -> dict:
    """Topic -> (schema name, schema encoding, schema data, message encoding) of every channel of a bag.

    Read from the MCAP summary of a finished file, or from the schema and
    channel records before the cut-off tail of one whose writer was killed.
    """
    from mcap.records import Channel, Schema

    out = {}
    for f in resolve_bag(path).mcaps:
        schemas, channels = {}, {}
        try:
            if is_finished(f):
                from mcap.reader import make_reader

                with open(f, "rb") as fh:
                    summary = make_reader(fh).get_summary()
                if summary is not None:
                    schemas, channels = summary.schemas, summary.channels
            else:
                from mcap.stream_reader import StreamReader

                with open(f, "rb") as fh:
                    records = StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30).records
                    while True:
                        try:
                            rec = next(records)
                        except StopIteration:
                            break
                        except Exception:  # noqa: BLE001 - the cut-off tail of a killed writer
                            break
                        if isinstance(rec, Schema):
                            schemas[rec.id] = rec
                        elif isinstance(rec, Channel):
                            channels[rec.id] = rec
        except (OSError, ValueError) as exc:
            raise bag_error(f, f"cannot be read ({exc.__class__.__name__}: {exc})") from None
        for ch in channels.values():
            sc = schemas.get(ch.schema_id)
            if sc is not None:
                out.setdefault(ch.topic, (sc.name, sc.encoding, bytes(sc.data), ch.message_encoding))
    return out


def _clamp_speed(speed) -> float:
    try:
        s = float(speed)
    except (TypeError, ValueError):
        return 1.0
    if not s == s:  # NaN
        return 1.0
    return min(MAX_SPEED, max(MIN_SPEED, s))


class BagPlayer:
    """Play a bag's messages into foxglove channels.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder or ``.mcap`` file.
    speed : float
        Initial playback speed factor.
    loop : bool
        Start again from the beginning at the end instead of stopping.
    autoplay : bool
        Start playing when the first client subscribes.
    context : foxglove.Context, optional
        Where the channels live (default a new one); give the same to ``foxglove.start_server``.

    Attributes
    ----------
    topics : dict
        Topic -> number of messages.
    start_ns, end_ns : int
        The bag's first and last log time.
    """

    def __init__(self, path, *, speed: float = 1.0, loop: bool = False, autoplay: bool = True, context=None):
        import foxglove

        self.path = Path(path)
        self.context = context if context is not None else foxglove.Context()
        schemas = bag_channels(path)
        msgs = sorted(
            ((m.log_time_ns, m.topic, m.message) for m in open_bag(path, raw=True) if m.topic in schemas),
            key=lambda x: x[0],
        )
        if not msgs:
            raise bag_error(path, "has no CDR messages to play")
        self.times = [t for t, _, _ in msgs]
        self._topic = [topic for _, topic, _ in msgs]
        self._data = [data for _, _, data in msgs]
        self.topics = {}
        for topic in self._topic:
            self.topics[topic] = self.topics.get(topic, 0) + 1
        self.channels = {}
        for topic in sorted(self.topics):
            name, encoding, data, message_encoding = schemas[topic]
            self.channels[topic] = foxglove.Channel(
                topic,
                message_encoding=message_encoding,
                context=self.context,
                schema=foxglove.Schema(name=name, encoding=encoding, data=data),
            )
        self.start_ns, self.end_ns = self.times[0], self.times[-1]
        self.loop = bool(loop)
        self.autoplay = bool(autoplay)
        self.lock = threading.Lock()
        self.speed = _clamp_speed(speed)
        self.index = 0
        self.playing = False
        self.ended = False
        self.started = False  # playback has started, or a client took control: no autoplay any more
        self._anchor_log = self.start_ns
        self._anchor_wall = time.monotonic_ns()
        self._last_time_sent = 0
        self._pending_states: list = []  # states to broadcast from the playback loop (not from a server callback)
        self._subscribed = False
        self.logged = 0

    # -- time ------------------------------------------------------------------------------------------------------

    def current_time(self, now_ns: int | None = None) -> int:
        """The playback time (ns, the bag's log-time clock)."""
        if not self.playing:
            return self._anchor_log
        now = time.monotonic_ns() if now_ns is None else now_ns
        return min(self.end_ns, self._anchor_log + int((now - self._anchor_wall) * self.speed))

    def _reanchor(self, log_ns: int) -> None:
        self._anchor_log = int(log_ns)
        self._anchor_wall = time.monotonic_ns()

    def _seek(self, t_ns: int) -> None:
        t = min(self.end_ns, max(self.start_ns, int(t_ns)))
        self.index = bisect.bisect_left(self.times, t)
        self.ended = False
        self._reanchor(t)

    # -- control ---------------------------------------------------------------------------------------------------

    def state(self, did_seek: bool = False, request_id: str | None = None):
        from foxglove.websocket import PlaybackState, PlaybackStatus

        status = (
            PlaybackStatus.Ended if self.ended else (PlaybackStatus.Playing if self.playing else PlaybackStatus.Paused)
        )
        return PlaybackState(
            status=status,
            current_time=self.current_time(),
            playback_speed=self.speed,
            did_seek=did_seek,
            request_id=request_id,
        )

    def play(self) -> bool:
        """Resume (from the beginning after the end); returns whether that was a seek."""
        seek = self.ended
        if seek:
            self._seek(self.start_ns)
        if not self.playing:
            self._reanchor(self._anchor_log)
        self.playing = self.started = True
        return seek

    def pause(self) -> None:
        if self.playing:
            self._reanchor(self.current_time())
        self.playing = False

    def set_speed(self, speed) -> None:
        self._reanchor(self.current_time())
        self.speed = _clamp_speed(speed)

    def control(self, request):
        """Apply a ``PlaybackControlRequest`` (seek, speed, play or pause); returns the new ``PlaybackState``."""
        from foxglove.websocket import PlaybackCommand

        with self.lock:
            self.started = True  # the client has taken control: no autoplay after this
            did_seek = request.seek_time is not None
            if did_seek:
                self._seek(request.seek_time)
            self.set_speed(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                did_seek = self.play() or did_seek
            else:
                self.pause()
            return self.state(did_seek=did_seek, request_id=request.request_id)

    def on_first_subscriber(self) -> None:
        """Autoplay: ask the playback loop to start playing (once); called from the server's thread."""
        self._subscribed = True  # only a flag: the server thread never waits for the player's lock

    # -- the playback loop -----------------------------------------------------------------------------------------

    def step(self, server) -> float:
        """Log every message that is due, broadcast time and state changes; returns seconds to sleep.

        The player's lock is held only to decide what is due; the messages are logged and the states
        broadcast outside it, so a server callback waiting for the lock never waits for the server.
        """
        time_to_send = None
        with self.lock:
            if self._subscribed and self.autoplay and not self.started:
                self.play()
                self._pending_states.append(self.state())
            states, self._pending_states = self._pending_states, []
            wait = IDLE_S
            first = last = self.index
            if self.playing:
                now = time.monotonic_ns()
                t_play = self.current_time(now)
                last = min(bisect.bisect_right(self.times, t_play, lo=first), first + BATCH)
                self.index = last
                if now - self._last_time_sent >= 1e9 / TIME_RATE_HZ:
                    time_to_send, self._last_time_sent = t_play, now
                if self.index >= len(self.times):
                    if self.loop:
                        self._seek(self.start_ns)
                        states.append(self.state(did_seek=True))
                    else:
                        self._reanchor(self.end_ns)
                        self.playing, self.ended = False, True
                        time_to_send = self.end_ns
                        states.append(self.state())
                    wait = 0.0
                elif last - first == BATCH:
                    wait = 0.0
                else:
                    wait = min(IDLE_S, (self.times[self.index] - t_play) / self.speed / 1e9)
        for i in range(first, last):
            self.channels[self._topic[i]].log(self._data[i], log_time=self.times[i])
        self.logged += last - first
        if time_to_send is not None:
            server.broadcast_time(time_to_send)
        for s in states:
            server.broadcast_playback_state(s)
        return max(0.0, wait)


def make_listener(player: BagPlayer):
    """The ``ServerListener`` that hands playback control requests and first subscriptions to ``player``."""
    from foxglove.websocket import ServerListener

    class _Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            player.on_first_subscriber()

        def on_playback_control_request(self, playback_control_request):
            return player.control(playback_control_request)

    return _Listener()


def serve(player: BagPlayer, host: str, port: int, stop=lambda: False, on_listening=None):
    """Start the server for ``player`` and run its playback loop until ``stop()`` is true.

    Parameters
    ----------
    on_listening : callable, optional
        Called with the started ``WebSocketServer`` once it listens.

    Raises
    ------
    RuntimeError
        The server cannot listen (port in use, bad address).
    """
    import foxglove
    from foxglove.websocket import Capability

    server = foxglove.start_server(
        name=f"mixed_coord view {player.path.name}",
        host=host,
        port=port,
        context=player.context,
        capabilities=[Capability.Time],
        playback_time_range=(player.start_ns, player.end_ns),
        server_listener=make_listener(player),
    )
    try:
        if on_listening is not None:
            on_listening(server)
        while not stop():
            time.sleep(player.step(server))
    finally:
        server.stop()
