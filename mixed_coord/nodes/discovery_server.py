"""discovery_server: the graph's Fast DDS discovery server, a ROS participant and nothing more.

    python -m mixed_coord.nodes.discovery_server PROFILE

``mixed-coord launch --discovery-server ADDR[:PORT]`` starts it on the machine whose address ADDR is, with the
SERVER profile it wrote there (``fastdds_server.xml``: discovery protocol SERVER, GUID prefix
``44.53.00.5f.45.50.52.4f.53.49.4d.41``, listening on ADDR:PORT over UDP); every node on every machine is a
CLIENT of it (``fastdds_network.xml``). The server relays who is where; the nodes then talk to each other
directly. It prints ``MIXED_COORD_UP`` once its participant exists and runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import os
import sys

from ..core.topics import UP_LINE

NODE_NAME = "discovery_server"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or not os.path.isfile(argv[0]):
        print("usage: python -m mixed_coord.nodes.discovery_server PROFILE (a Fast DDS XML file)", file=sys.stderr)
        return 2
    # Fast DDS reads the profile when the participant is created (rclpy.init below), from the environment
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.path.abspath(argv[0])
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=[])
    node = rclpy.create_node(NODE_NAME)
    print(UP_LINE, flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
