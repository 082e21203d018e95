"""Pieces of plant_node that need no node: reading commands from CDR, comparing twists, copying odometry."""

from __future__ import annotations

import struct

from nav_msgs.msg import Odometry

#: relative tolerance of "the limits left the command as it was" (the twist -> input -> twist round trip rounds)
SAME_TOL = 1e-12
_CDR_HDR = 4
_TWIST = struct.Struct("6d")


def parse_twist(raw, stamped: bool):
    """(stamp_ns or None, (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)) of a CDR geometry_msgs/TwistStamped or
    Twist; ValueError (or struct.error) when the bytes are not one."""
    raw = bytes(raw)
    if len(raw) < _CDR_HDR or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError("not plain CDR")
    e = "<" if raw[1] == 1 else ">"
    stamp = None
    off = _CDR_HDR
    if stamped:
        sec, nsec = struct.unpack_from(e + "iI", raw, off)
        (n,) = struct.unpack_from(e + "I", raw, off + 8)
        if n < 1 or off + 12 + n > len(raw) or raw[off + 11 + n] != 0 or nsec >= 1_000_000_000:
            raise ValueError("bad header")
        off += 12 + n
        off += -(off - _CDR_HDR) % 8
        stamp = sec * 1_000_000_000 + nsec
    if not 0 <= len(raw) - (off + _TWIST.size) <= 3:
        # shorter than the six doubles, or longer than them and CDR's padding to 4 bytes: another message
        raise ValueError(f"{len(raw)} bytes, not a {'TwistStamped' if stamped else 'Twist'}")
    return stamp, struct.unpack_from(e + "6d", raw, off)


def _same(a, b) -> bool:
    """Equal to rounding: every component within SAME_TOL of the larger vector's size (a component that
    is zero in one and 1e-17 in the other is the same)."""
    scale = max([abs(x) for x in a] + [abs(y) for y in b])
    return all(x == y or abs(x - y) <= SAME_TOL * scale for x, y in zip(a, b))


def _floats(v) -> tuple:
    return tuple(float(x) for x in v)


def _copy_odom(o):
    """A copy of an Odometry message (the node reuses one for every publication)."""
    c = Odometry()
    c.header.stamp.sec, c.header.stamp.nanosec = o.header.stamp.sec, o.header.stamp.nanosec
    c.header.frame_id, c.child_frame_id = o.header.frame_id, o.child_frame_id
    p, q = c.pose.pose, o.pose.pose
    p.position.x, p.position.y = q.position.x, q.position.y
    p.orientation.z, p.orientation.w = q.orientation.z, q.orientation.w
    c.pose.covariance = o.pose.covariance
    c.twist.twist.linear.x, c.twist.twist.linear.y = o.twist.twist.linear.x, o.twist.twist.linear.y
    c.twist.twist.angular.z = o.twist.twist.angular.z
    return c
