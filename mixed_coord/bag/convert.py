"""A Result as the bag the ROS graph records, and a bag back as a Result.

Topics of a mixed_coord bag (names and types from :mod:`mixed_coord.core.topics`;
robots 1-based; one message per robot per sample; log time = header stamp =
t_k = k Ts in sim time):

- ``/mixed_coord/scenario``: std_msgs/msg/String, the scenario YAML, once at t = 0;
- ``/clock``: rosgraph_msgs/msg/Clock, samples 0..N;
- ``/robot_<i>/odom``: nav_msgs/msg/Odometry, 0..N;
- ``/robot_<i>/reference``: geometry_msgs/msg/PoseStamped, 0..N;
- ``/robot_<i>/tracking_error``: mixed_coord_msgs/msg/TrackingError, 0..N;
- ``/robot_<i>/cmd_vel``: geometry_msgs/msg/TwistStamped (``robot_<i>/base_link``), 0..N-1;
- ``/robot_<i>/coupling``: geometry_msgs/msg/Vector3Stamped, 0..N-1;
- ``/robot_<i>/neighbour_errors``: mixed_coord_msgs/msg/NeighbourErrors, 0..N-1;
- ``/formation/metrics``: mixed_coord_msgs/msg/FormationMetrics, 0..N (running P^form);
- ``/tf``: tf2_msgs/msg/TFMessage, 0..N: ``map -> robot_<i>/base_link`` (the odometry's pose) and
  ``map -> robot_<i>/reference`` of every robot;
- ``/markers``: visualization_msgs/msg/MarkerArray at the visualisation rate (every
  :func:`~mixed_coord.core.markers.viz_every` samples and the last): the fleet's view
  (:mod:`mixed_coord.core.markers`), so the bag opens in Foxglove's 3D panel as it is.

Frames (REP-103/105): poses and references in ``map``; odometry
``child_frame_id`` ``robot_<i>/base_link`` with ``twist.twist`` the body twist
(u, s, r) applied from that sample (zero at the last one); orientation the
quaternion (0, 0, sin θ/2, cos θ/2); tracking errors and coupling terms in
the robot's body frame (unicycles, ``FRAME_BODY``) or the world frame (omni
robots, ``FRAME_WORLD``). ``rosbag2`` custom_data carries
``mixed_coord.engine``, ``.status``, ``.message``.
"""

from __future__ import annotations

import math

import numpy as np
import yaml

from ..core import topics as tp
from ..core.errors import ConfigError
from ..core.io import load_yaml
from ..core.metrics import MetricsAccumulator, gaps_text, pair_indices, settle_windows
from ..core.scenario import Scenario, scenario_from_dict
from ..core.step import received_values, shared_errors
from ..sim.result import Result
from .reader import is_finished, open_bag, resolve_bag
from .writer import BagWriter, qos_profiles_yaml

CUSTOM_KEYS = ("engine", "status", "message")
FRAME_BODY, FRAME_WORLD = 0, 1


def recorded_topics(m: int) -> dict:
    """Every topic of a mixed_coord bag of ``m`` robots: name -> (type, offered QoS YAML).

    The scenario topic is reliable and transient-local (depth 1), so a late
    subscriber of a replay still gets it; all others reliable, volatile, keep last 10.
    """
    reliable = qos_profiles_yaml()
    out = {
        tp.SCENARIO_TOPIC: (tp.SCENARIO_TYPE, qos_profiles_yaml(durability="transient_local", depth=1)),
        tp.CLOCK_TOPIC: (tp.CLOCK_TYPE, reliable),
    }
    for i in range(1, m + 1):
        for name in ("odom", "reference", "tracking_error", "cmd_vel", "coupling", "neighbour_errors"):
            out[tp.robot_topic(i, name)] = (tp.ROBOT_TOPICS[name], reliable)
    out[tp.METRICS_TOPIC] = (tp.METRICS_TYPE, reliable)
    view = qos_profiles_yaml(depth=100)
    out[tp.TF_TOPIC] = (tp.TF_TYPE, view)
    out[tp.MARKERS_TOPIC] = (tp.MARKERS_TYPE, view)
    return out


def _error_frame(unicycle: bool, robot: int) -> tuple[int, str]:
    return (FRAME_BODY, tp.body_frame(robot)) if unicycle else (FRAME_WORLD, tp.WORLD_FRAME)


def result_to_bag(result: Result, scenario: Scenario, path, **writer_options):
    """Write an in-process Result as the bag the ROS graph records.

    Parameters
    ----------
    result : Result
        T samples of m robots (T - 1 commands).
    scenario : Scenario
        The scenario that produced it (recorded as YAML on ``/mixed_coord/scenario``).
    path : str or Path
        The new bag folder.
    **writer_options
        Passed to :class:`~mixed_coord.bag.writer.BagWriter`.

    Returns
    -------
    Path
        The bag folder.

    Notes
    -----
    Neighbour errors: the Result stores, per sample k and link, the value the
    receiver held (NaN before anything arrived); with the link's delay d
    (``scenario.link_delay_steps``) that is the sender's sample k - d, which
    becomes the entry's ``sample_index``, ``sequence`` and stamp. Its e_theta is
    the sender's e_theta at k - d; its frame that of the shared numbers.
    """
    sc = scenario
    T, m = result.q.shape[0], result.m
    if m != sc.m:
        raise ConfigError("scenario", sc.name, f"has {sc.m} robots but the Result has {m}")
    if T > sc.steps + 1 or not np.allclose(result.t, sc.times[:T], rtol=0, atol=1e-9 * max(1.0, sc.ts_s)):
        raise ConfigError(
            "scenario",
            sc.name,
            f"its time grid (Ts = {sc.ts_s} s, {sc.steps} steps) does not match the Result's {T} samples",
        )
    links = [tuple(int(v) for v in lk) for lk in np.asarray(result.links).reshape(-1, 2)]
    if links != [tuple(lk) for lk in sc.topology.links]:
        raise ConfigError("scenario", sc.name, "its topology links differ from the Result's")
    uni = [not mo.holonomic for mo in sc.models]
    custom = {"mixed_coord." + k: str(result.meta.get(k, "") or "") for k in CUSTOM_KEYS}
    writer_options.setdefault("custom_data", custom)
    w = BagWriter(path, **writer_options)
    with w:
        _write_result(w, result, sc, T, m, links, uni)
    return w.path


def _write_result(w: BagWriter, result: Result, sc: Scenario, T: int, m: int, links, uni) -> None:
    ty = w.typestore.types
    Time, Header = ty["builtin_interfaces/msg/Time"], ty["std_msgs/msg/Header"]
    Vec3, Point, Quat = (
        ty["geometry_msgs/msg/Vector3"],
        ty["geometry_msgs/msg/Point"],
        ty["geometry_msgs/msg/Quaternion"],
    )
    Pose, Twist = ty["geometry_msgs/msg/Pose"], ty["geometry_msgs/msg/Twist"]
    TwistSt = ty[tp.CMD_VEL_TYPE]
    PoseCov, TwistCov = ty["geometry_msgs/msg/PoseWithCovariance"], ty["geometry_msgs/msg/TwistWithCovariance"]
    Odom, PoseSt, Vec3St = ty[tp.ODOM_TYPE], ty[tp.REFERENCE_TYPE], ty[tp.COUPLING_TYPE]
    TE, NE, FM = ty[tp.TRACKING_ERROR_TYPE], ty[tp.NEIGHBOUR_ERRORS_TYPE], ty[tp.METRICS_TYPE]
    Clock, String = ty[tp.CLOCK_TYPE], ty[tp.SCENARIO_TYPE]

    h = {name: w.add_topic(name, typ, qos) for name, (typ, qos) in recorded_topics(m).items()}
    ts_ns = [tp.sample_time_ns(k, sc.ts_s) for k in range(T)]
    stamps = [Time(sec=n // 1_000_000_000, nanosec=n % 1_000_000_000) for n in ts_ns]
    zero36 = np.zeros(36)

    def header(k, frame):
        return Header(stamp=stamps[k], frame_id=frame)

    w.write_msg(h[tp.SCENARIO_TOPIC], String(data=sc.to_yaml()), 0)
    q, qr, e = result.q.tolist(), result.q_ref.tolist(), result.e.tolist()
    tw, cp, rc = result.twists.tolist(), result.coupling.tolist(), result.received.tolist()
    delays = [int(d) for d in sc.link_delay_steps]
    src = sc.channels.realisation.src if sc.channels.random else None
    frames = [_error_frame(uni[i], i + 1) for i in range(m)]
    shared_frame = frames if sc.sharing == "as-measured" else [(FRAME_WORLD, tp.WORLD_FRAME)] * m
    # /robot_<i>/tracking_error carries what robot i shares (RobotAgent.shared), as the robot nodes publish it.
    sent = shared_errors(result.e, result.q[..., 2], sc.body_frame[None, :], sc.sharing).tolist()
    by_receiver = [[(n, s) for n, (r, s) in enumerate(links) if r == i] for i in range(m)]
    pairs = pair_indices(m)
    pair_i = (pairs[:, 0] + 1).astype(np.uint32)
    pair_j = (pairs[:, 1] + 1).astype(np.uint32)
    acc = MetricsAccumulator(m, sc.ts_s, settle_windows(sc.perturbations, sc.steps))
    topic = {(i, name): h[tp.robot_topic(i + 1, name)] for i in range(m) for name in tp.ROBOT_TOPICS}
    zero_tw = Twist(linear=Vec3(x=0.0, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=0.0))
    # /tf and the markers: the supervisor's FleetView (ROS-free), fed the values each receiver holds
    from ..nodes.view import FleetView

    view = FleetView(sc)
    held = np.full(len(links), -1, dtype=np.int64)

    for k in range(T):
        t_ns = ts_ns[k]
        has_cmd = k < T - 1
        w.write_msg(h[tp.CLOCK_TOPIC], Clock(clock=stamps[k]), t_ns)
        for i in range(m):
            x, y, th = q[k][i]
            twist = (
                Twist(linear=Vec3(x=tw[k][i][0], y=tw[k][i][1], z=0.0), angular=Vec3(x=0.0, y=0.0, z=tw[k][i][2]))
                if has_cmd
                else zero_tw
            )
            w.write_msg(
                topic[i, "odom"],
                Odom(
                    header=header(k, tp.WORLD_FRAME),
                    child_frame_id=tp.body_frame(i + 1),
                    pose=PoseCov(
                        pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=_quat(Quat, th)), covariance=zero36
                    ),
                    twist=TwistCov(twist=twist, covariance=zero36),
                ),
                t_ns,
            )
            xr, yr, thr = qr[k][i]
            w.write_msg(
                topic[i, "reference"],
                PoseSt(
                    header=header(k, tp.WORLD_FRAME),
                    pose=Pose(position=Point(x=xr, y=yr, z=0.0), orientation=_quat(Quat, thr)),
                ),
                t_ns,
            )
            fr, fid = frames[i]
            tfr, tfid = shared_frame[i]
            w.write_msg(
                topic[i, "tracking_error"],
                TE(
                    header=header(k, tfid),
                    robot_id=i + 1,
                    sequence=k,
                    sample_index=k,
                    e_x=sent[k][i][0],
                    e_y=sent[k][i][1],
                    e_theta=e[k][i][2],
                    frame=tfr,
                ),
                t_ns,
            )
            if not has_cmd:
                continue
            w.write_msg(topic[i, "cmd_vel"], TwistSt(header=header(k, tp.body_frame(i + 1)), twist=twist), t_ns)
            w.write_msg(
                topic[i, "coupling"],
                Vec3St(header=header(k, fid), vector=Vec3(x=cp[k][i][0], y=cp[k][i][1], z=0.0)),
                t_ns,
            )
            entries = []
            for n, s in by_receiver[i]:
                ex, ey = rc[k][n]
                if not (math.isfinite(ex) and math.isfinite(ey)):
                    continue
                ks = k - delays[n] if src is None else int(src[n, k])
                if ks < 0:
                    raise ConfigError(
                        "scenario",
                        sc.name,
                        f"robot {i + 1} holds robot {s + 1}'s error at sample "
                        f"{k}, before anything can arrive with a delay of {delays[n]} samples",
                    )
                sfr, sfid = shared_frame[s]
                entries.append(
                    TE(
                        header=header(ks, sfid),
                        robot_id=s + 1,
                        sequence=ks,
                        sample_index=ks,
                        e_x=ex,
                        e_y=ey,
                        e_theta=e[ks][s][2],
                        frame=sfr,
                    )
                )
            w.write_msg(
                topic[i, "neighbour_errors"],
                NE(header=header(k, ""), receiver=i + 1, sample_index=k, errors=entries),
                t_ns,
            )
        if has_cmd:
            for n in range(len(links)):
                if math.isfinite(rc[k][n][0]):
                    held[n] = k - delays[n] if src is None else int(src[n, k])
        view.set_held(held)
        _tf, tf_bag, markers = view.sample(k, q[k], qr[k], e[k])
        w.write(h[tp.TF_TOPIC], tf_bag, t_ns)
        if markers is not None:
            w.write(h[tp.MARKERS_TOPIC], markers, t_ns)
        acc.update(k, result.q[k], result.q_ref[k], result.e[k], result.coupling[k] if has_cmd else None)
        w.write_msg(
            h[tp.METRICS_TOPIC],
            FM(
                header=header(k, tp.WORLD_FRAME),
                sample_index=k,
                p_form=acc.p_form(),
                pair_i=pair_i,
                pair_j=pair_j,
                pair_distance_errors=np.asarray(acc.last_delta, dtype=np.float64),
                lyapunov_v=acc.last_v,
                coupling_power=acc.last_phi if has_cmd else math.nan,
                samples=acc.samples,
            ),
            t_ns,
        )


def _quat(Quat, theta: float):
    half = 0.5 * theta
    return Quat(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def _yaw(z: float, w: float) -> float:
    """θ of the quaternion (0, 0, z, w), in (-π, π] (the exact inverse of :func:`_quat` there)."""
    th = 2.0 * math.atan2(z, w)
    if th > math.pi or th <= -math.pi:
        th = math.pi - (math.pi - th) % (2.0 * math.pi)
    return th


def _robot_of(topic: str, m: int):
    """(robot index 0-based, leaf name) of ``/robot_<i>/<name>``, or None."""
    parsed = tp.parse_robot_topic(topic)
    if parsed is None:
        return None
    i, name = parsed
    return (i - 1, name) if 1 <= i <= m and name in tp.ROBOT_TOPICS else None


def _sample(stamp, ts_ns: float) -> int:
    return int(round((stamp.sec * 1_000_000_000 + stamp.nanosec) / ts_ns))


def scenario_of_bag(path) -> Scenario:
    """The scenario recorded on ``/mixed_coord/scenario`` (``scenario_from_dict`` of its YAML).

    Raises
    ------
    ConfigError
        The bag records no scenario, or the recorded one does not validate.
    """
    for msg in open_bag(path, topics=[tp.SCENARIO_TOPIC]):
        try:
            raw = load_yaml(msg.message.data)
        except yaml.YAMLError as exc:
            raise ConfigError("BAG", str(path), f"its {tp.SCENARIO_TOPIC} message is not YAML ({exc})") from None
        return scenario_from_dict(raw, source=f"{path} ({tp.SCENARIO_TOPIC})")
    raise ConfigError("BAG", str(path), f"the bag records no {tp.SCENARIO_TOPIC}; give the scenario explicitly")


def bag_to_result(path, scenario: Scenario | None = None) -> Result:
    """Rebuild the Result of a run from its bag.

    Parameters
    ----------
    path : str or Path
        A bag written by :func:`result_to_bag` or recorded from the ROS graph
        (also an unfinished one, see :func:`~mixed_coord.bag.reader.open_bag`).
    scenario : Scenario, optional
        Default: the scenario the bag records.

    Returns
    -------
    Result
        T = 1 + the last sample any robot's odom, reference or tracking error
        reaches. Poses from odometry (θ from the quaternion, unwrapped along time
        and anchored at the initial heading so it is continuous), references (θ in
        (-π, π]), errors, twists from ``cmd_vel`` (a plain Twist: sample = round(log time / Ts),
        after removing the robot's median log-time-minus-stamp offset of its
        odometry), inputs from the twists (``model.input_for_twist``, padded to 3),
        coupling, held neighbour errors (newest sender sample per link as of each
        sample, NaN before the first). Every message is attributed to its sample by
        its header stamp (tracking errors by their sample index), never by when the
        recorder logged it; only a plain unstamped ``Twist`` on cmd_vel (a bag of
        another recorder) falls back to its log time. Missing samples are NaN; ``meta['gaps']`` maps
        a robot (1-based) to its [(first, last)] missing sample ranges; status is
        'incomplete' when samples are missing, otherwise the recorded one.
    """
    files = resolve_bag(path)
    sc = scenario if scenario is not None else scenario_of_bag(path)
    m, N, ts_ns = sc.m, sc.steps, sc.ts_s * 1e9
    L = len(sc.topology.links)
    link_of = {lk: n for n, lk in enumerate(sc.topology.links)}
    q = np.full((N + 1, m, 3), np.nan)
    qr, e = q.copy(), q.copy()
    twists = np.full((N + 1, m, 3), np.nan)
    coupling = np.full((N + 1, m, 2), np.nan)
    offsets = [[] for _ in range(m)]
    cmds = [[] for _ in range(m)]
    deliveries = [[] for _ in range(m)]
    wanted = [tp.robot_topic(i + 1, n) for i in range(m) for n in tp.ROBOT_TOPICS]
    for msg in open_bag(path, topics=wanted):
        which = _robot_of(msg.topic, m)
        if which is None:
            continue
        i, name = which
        o = msg.message
        if name == "cmd_vel":
            if hasattr(o, "header"):  # TwistStamped: the sample is its stamp
                tw = o.twist
                k = _sample(o.header.stamp, ts_ns)
                if 0 <= k <= N:
                    twists[k, i] = (tw.linear.x, tw.linear.y, tw.angular.z)
            else:  # a plain Twist (bags of other recorders): attributed by log time
                cmds[i].append((msg.log_time_ns, o.linear.x, o.linear.y, o.angular.z))
            continue
        if name == "neighbour_errors":
            deliveries[i].append(
                (int(o.sample_index), [(int(x.robot_id) - 1, int(x.sample_index), x.e_x, x.e_y) for x in o.errors])
            )
            continue
        k = int(o.sample_index) if name == "tracking_error" else _sample(o.header.stamp, ts_ns)
        if not 0 <= k <= N:
            continue
        if name == "odom":
            p = o.pose.pose
            q[k, i] = (p.position.x, p.position.y, _yaw(p.orientation.z, p.orientation.w))
            st = o.header.stamp
            offsets[i].append(msg.log_time_ns - (st.sec * 1_000_000_000 + st.nanosec))
        elif name == "reference":
            p = o.pose
            qr[k, i] = (p.position.x, p.position.y, _yaw(p.orientation.z, p.orientation.w))
        elif name == "tracking_error":
            e[k, i] = (o.e_x, o.e_y, o.e_theta)
        elif name == "coupling":
            coupling[k, i] = (o.vector.x, o.vector.y)
    present = np.isfinite(q[..., 0]) | np.isfinite(qr[..., 0]) | np.isfinite(e[..., 0])
    ks = np.nonzero(present.any(axis=1))[0]
    if ks.size == 0:
        raise ConfigError("BAG", str(path), "the bag holds no odometry, reference or tracking error of any robot")
    T = int(ks[-1]) + 1
    for i in range(m):
        off = int(np.median(offsets[i])) if offsets[i] else 0
        for log_ns, u, s, r in cmds[i]:
            k = int(round((log_ns - off) / ts_ns))
            if 0 <= k < T - 1:
                twists[k, i] = (u, s, r)
    received = _held_values(deliveries, link_of, T, L)
    q, qr, e = q[:T], qr[:T], e[:T]
    twists, coupling = twists[: T - 1], coupling[: T - 1]
    _unwrap_headings(q, sc)
    if sc.sharing != "as-measured":  # recorded: R(θ) e of unicycles; the Result holds the errors the laws used
        e[..., :2] = received_values(e[..., :2], q[..., 2], sc.body_frame[None, :], sc.sharing)
    try:
        inputs = _inputs(sc, twists)
    except ConfigError as exc:
        raise exc.with_source(f"{path} (cmd_vel)") from None
    gaps = _gaps(q, qr, e, twists, coupling)
    for n, (r, _) in enumerate(sc.topology.links):
        for a, b in gaps.get(r + 1, []):
            received[a : min(b + 1, T - 1), n] = np.nan
    finished = all(is_finished(f) for f in files.mcaps)
    custom = files.custom_data
    status, message = _status(custom, finished, T, N, gaps)
    meta = {
        "scenario": sc.data,
        "types": list(sc.types),
        "status": status,
        "message": message,
        "engine": custom.get("mixed_coord.engine") or "ros",
        "gaps": gaps,
        "bag": str(files.path),
    }
    return Result(
        t=sc.times[:T].copy(),
        q=q,
        q_ref=qr,
        e=e,
        inputs=inputs,
        twists=twists,
        coupling=coupling,
        received=received,
        links=np.array(sc.topology.links, dtype=np.int64).reshape(-1, 2),
        meta=meta,
    )


def bag_markers(path, k: int | None = None) -> tuple[int, list]:
    """(sample, markers) of the bag's ``/markers`` array at sample k (or the last one before it; default: the
    last of the bag), each marker as :class:`~mixed_coord.core.markers.Marker` plain data.

    Raises
    ------
    ConfigError
        The bag records no markers (before k).
    """
    from ..core.markers import from_message

    sc_ts = None
    found = None
    for msg in open_bag(path, topics=[tp.MARKERS_TOPIC]):
        arr = msg.message.markers
        if not arr:
            continue
        if sc_ts is None:
            sc_ts = scenario_of_bag(path).ts_s * 1e9
        kk = _sample(arr[0].header.stamp, sc_ts)
        if k is not None and kk > k:
            break
        found = (kk, arr)
    if found is None:
        raise ConfigError(
            "BAG",
            str(path),
            f"the bag records no {tp.MARKERS_TOPIC}" + (f" at or before sample {k}" if k is not None else ""),
        )
    return found[0], [from_message(x) for x in found[1]]


def _held_values(deliveries, link_of: dict, T: int, L: int) -> np.ndarray:
    """(T - 1, L, 2) newest neighbour value each receiver holds at each sample (Inbox semantics)."""
    received = np.full((max(T - 1, 0), L, 2), np.nan)
    for r, items in enumerate(deliveries):
        items.sort(key=lambda it: it[0])
        held: dict = {}
        n = 0
        for k in range(T - 1):
            while n < len(items) and items[n][0] <= k:
                for s, k_sent, ex, ey in items[n][1]:
                    link = link_of.get((r, s))
                    if link is not None and (link not in held or k_sent > held[link][0]):
                        held[link] = (k_sent, ex, ey)
                n += 1
            for link, (_, ex, ey) in held.items():
                received[k, link] = (ex, ey)
    return received


def _unwrap_headings(q: np.ndarray, sc: Scenario) -> None:
    """Unwrap θ (T, m) in place over each robot's recorded samples, anchored at its initial heading."""
    q0 = sc.initial_state()
    for i in range(q.shape[1]):
        ok = np.isfinite(q[:, i, 2])
        if not ok.any():
            continue
        th = np.unwrap(q[ok, i, 2])
        first = int(np.argmax(ok))
        anchor = q0[i, 2] if first == 0 else sc.reference.q_ref[first, i, 2]
        th += 2.0 * np.pi * np.round((anchor - th[0]) / (2.0 * np.pi))
        q[ok, i, 2] = th


def _inputs(sc: Scenario, twists: np.ndarray) -> np.ndarray:
    """(T - 1, m, n) model inputs of the twists (n = the largest input size, at least 3), NaN where the twist
    is missing."""
    width = max([3] + [mo.input_size for mo in sc.models])
    out = np.full(twists.shape[:2] + (width,), np.nan)
    for i, model in enumerate(sc.models):
        ok = np.all(np.isfinite(twists[:, i]), axis=-1)
        if ok.any():
            inp = np.asarray(model.input_for_twist(twists[ok, i]))
            vals = np.zeros((inp.shape[0], width))
            vals[:, : inp.shape[-1]] = inp
            out[ok, i] = vals
    return out


def _ranges(missing: np.ndarray) -> list:
    idx = np.nonzero(missing)[0]
    if idx.size == 0:
        return []
    breaks = np.nonzero(np.diff(idx) > 1)[0]
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def _gaps(q, qr, e, twists, coupling) -> dict:
    """Robot (1-based) -> [(first_missing_k, last_missing_k), ...] over every per-sample topic."""
    T = q.shape[0]
    out = {}
    for i in range(q.shape[1]):
        miss = ~(np.isfinite(q[:, i, 0]) & np.isfinite(qr[:, i, 0]) & np.isfinite(e[:, i, 0]))
        miss[: T - 1] |= ~(np.all(np.isfinite(twists[:, i]), -1) & np.isfinite(coupling[:, i, 0]))
        rng = _ranges(miss)
        if rng:
            out[i + 1] = rng
    return out


def _status(custom: dict, finished: bool, T: int, N: int, gaps: dict) -> tuple[str, str]:
    recorded = custom.get("mixed_coord.status") or ""
    # an incomplete run's recorded message names its gaps, which are recomputed here from what the bag holds
    notes = [custom.get("mixed_coord.message") or ""] if recorded != "incomplete" else []
    if not finished:
        notes.append("recovered from a bag whose writer did not close it")
    if T < N + 1 and recorded != "diverged":
        notes.append(f"the bag ends at sample {T - 1} of {N}")
    if gaps:
        notes.append("missing samples: " + gaps_text(gaps))
    message = "; ".join(x for x in notes if x)
    if recorded == "diverged":
        return "diverged", message
    if gaps or T < N + 1:
        return "incomplete", message
    # every sample is there: a writer killed after the last one still recorded 'running'
    return (recorded if recorded and recorded != "running" else "completed"), message
