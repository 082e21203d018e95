"""Child process of the graph tests: an outside ROS tool reading and setting a node's parameters.

    python param_client.py NODE TIMEOUT_S ACTION [ACTION ...]

ACTION is ``get:NAME`` or ``set:NAME=YAML_VALUE``; each result is one JSON
line ``{"action", "value"}`` (get) or ``{"action", "successful", "reason"}``
(set), through the node's standard parameter services as ``ros2 param`` uses
them. Exits 0 when every action was answered, 3 otherwise.
"""

import json
import sys
import time

import rclpy
import yaml
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter


def call(node, client, request, timeout_s):
    if not client.wait_for_service(timeout_sec=timeout_s):
        return None
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    return future.result()


def main(argv) -> int:
    target, timeout_s, actions = argv[0], float(argv[1]), argv[2:]
    rclpy.init()
    node = rclpy.create_node("param_client")
    get = node.create_client(GetParameters, f"{target}/get_parameters")
    put = node.create_client(SetParameters, f"{target}/set_parameters")
    ok = True
    deadline = time.monotonic() + timeout_s
    for action in actions:
        kind, _, rest = action.partition(":")
        left = max(1.0, deadline - time.monotonic())
        if kind == "get":
            res = call(node, get, GetParameters.Request(names=[rest]), left)
            if res is None or not res.values:
                ok = False
                continue
            value = Parameter.from_parameter_msg(type("P", (), {"name": rest, "value": res.values[0]})()).value
            print(json.dumps({"action": action, "value": value}), flush=True)
        else:
            name, _, text = rest.partition("=")
            req = SetParameters.Request(parameters=[Parameter(name, value=yaml.safe_load(text)).to_parameter_msg()])
            res = call(node, put, req, left)
            if res is None:
                ok = False
                continue
            r = res.results[0]
            print(json.dumps({"action": action, "successful": r.successful, "reason": r.reason}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
