"""Reading the few fields the supervisor needs straight from CDR bytes (no rclpy).

``rclpy.serialization.deserialize_message`` builds the whole Python message
(an Odometry with its two 36-element covariances) at ~0.1 ms a message; the
supervisor needs a stamp and a handful of doubles from each of ~7 m messages
per sample, so it reads them here with ``struct`` instead. Plain CDR (XCDR1,
encapsulation ``00 01`` little endian or ``00 00`` big endian): primitives
aligned to their size, counted from the end of the 4-byte encapsulation
header; strings are a uint32 length (with the NUL) and the bytes. The tests
check these readers against ``deserialize_message``.
"""

from __future__ import annotations

import math
import struct

_HDR = 4  # encapsulation header


def _fmt(raw) -> str:
    if raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not plain CDR (encapsulation {bytes(raw[:2]).hex()})")
    return "<" if raw[1] == 1 else ">"


def _align(off: int, n: int) -> int:
    r = (off - _HDR) % n
    return off + (n - r if r else 0)


def _skip_string(raw, off: int, e: str) -> int:
    off = _align(off, 4)
    (n,) = struct.unpack_from(e + "I", raw, off)
    return off + 4 + n


def _after_header(raw, e: str) -> int:
    """Offset just after a std_msgs/Header (stamp sec, nanosec, frame_id) at the start."""
    return _skip_string(raw, _HDR + 8, e)


def stamp_ns(raw) -> int:
    """header.stamp (ns) of a message that starts with a std_msgs/Header."""
    sec, nsec = struct.unpack_from(_fmt(raw) + "iI", raw, _HDR)
    return sec * 1_000_000_000 + nsec


def odom_pose(raw) -> tuple[float, float, float]:
    """(x, y, θ) of a nav_msgs/Odometry, θ = 2 atan2(q_z, q_w) (planar quaternion)."""
    e = _fmt(raw)
    off = _skip_string(raw, _after_header(raw, e), e)  # child_frame_id
    off = _align(off, 8)
    x, y, _z, _qx, _qy, qz, qw = struct.unpack_from(e + "7d", raw, off)
    return x, y, 2.0 * math.atan2(qz, qw)


def tracking_error_values(raw) -> tuple[int, float, float, float]:
    """(sample_index, e_x, e_y, e_theta) of a mixed_coord_msgs/TrackingError."""
    e = _fmt(raw)
    off = _align(_after_header(raw, e), 4) + 4          # robot_id
    off = _align(off, 8)
    _seq, k, ex, ey, eth = struct.unpack_from(e + "QQ3d", raw, off)
    return k, ex, ey, eth


def vector3_stamped(raw) -> tuple[float, float, float]:
    """(x, y, z) of a geometry_msgs/Vector3Stamped."""
    e = _fmt(raw)
    off = _align(_after_header(raw, e), 8)
    return struct.unpack_from(e + "3d", raw, off)
