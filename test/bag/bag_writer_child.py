"""Child process of the crash-safety test: write a bag until it is killed.

    python bag_writer_child.py BAG_DIR

Writes geometry_msgs/Twist messages on /robot_1/cmd_vel, message k with
linear.x = k and log time k * 10 ms, through BagWriter with a 50 ms flush
interval. After every flush it prints ``flushed N`` (N messages are then
with the operating system). It never closes the bag on purpose: the test
kills it with SIGKILL. It gives up by itself after 60 s (exit 3).
"""

import sys
import time

from mixed_coord.bag.writer import BagWriter


def main(path):
    w = BagWriter(path, flush_interval_s=0.05, chunk_size_bytes=1 << 20)
    ty = w.typestore.types
    Twist, Vec3 = ty["geometry_msgs/msg/Twist"], ty["geometry_msgs/msg/Vector3"]
    h = w.add_topic("/robot_1/cmd_vel", "geometry_msgs/msg/Twist")
    reported = 0
    deadline = time.monotonic() + 60.0
    k = 0
    while time.monotonic() < deadline:
        w.write_msg(h, Twist(linear=Vec3(x=float(k), y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=-1.0)), k * 10_000_000)
        k += 1
        if w.flushed_message_count != reported:
            reported = w.flushed_message_count
            print(f"flushed {reported}", flush=True)
        time.sleep(0.0002)
    return 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
