"""The hub (nodes.loop) in this process: a node that raises because the context was shut down under it (what
rclpy's signal thread does on SIGINT or SIGTERM, at any moment of a step) is stopped, not failed. And a node
process whose teardown hangs after its nodes ended says where."""

import pytest
from std_msgs.msg import String

from mixed_coord.nodes.events_hub import EventsHub
from mixed_coord.nodes.loop import EXIT_FAILED, EXIT_INTERRUPTED, Hub, WaitLoop

pytestmark = pytest.mark.ros
HUBS = pytest.mark.parametrize("hub", [Hub, EventsHub], ids=["hub", "events"])


def _node(ctx, name, shut_down=False, raises=None, stopped_status=None):
    from rclpy.node import Node

    class Stepper(Node):
        def steps(self):
            yield self.loop.wait(0.01)
            if shut_down:
                self.context.shutdown()
            if raises is not None:
                raise raises
            self.pub.publish(String(data=name))  # on a shut-down context: RCLError
            return 0

    node = Stepper(name, context=ctx)
    node.loop = WaitLoop(node)
    node.pub = node.create_publisher(String, "/hub_test", 10)
    if stopped_status is not None:
        node.stopped_status = lambda: stopped_status
    return node


@HUBS
def test_nodes_stopped_by_the_shutdown_mid_step_end_with_their_stop_status(rclpy_ctx, capfd, hub):
    """The first node shuts the context down and publishes: it ends with its own stopped_status (a plant's
    0); the second, publishing after it, has none and ends with 130; neither is reported failed."""
    a = _node(rclpy_ctx, "node_a", shut_down=True, stopped_status=0)
    b = _node(rclpy_ctx, "node_b")
    assert hub(rclpy_ctx).run([a, b]) == {"node_a": 0, "node_b": EXIT_INTERRUPTED}
    err = capfd.readouterr().err
    assert "node node_a stopped by the shutdown (RCLError(" in err and "node node_b stopped by the shutdown" in err
    assert "failed" not in err, err


@HUBS
def test_a_node_raising_while_the_context_runs_fails_alone(rclpy_ctx, capfd, hub):
    a = _node(rclpy_ctx, "node_a", raises=RuntimeError("broken law"), stopped_status=0)
    b = _node(rclpy_ctx, "node_b")
    assert hub(rclpy_ctx).run([a, b]) == {"node_a": EXIT_FAILED, "node_b": 0}
    err = capfd.readouterr().err
    assert "error: node node_a failed:" in err and "RuntimeError: broken law" in err and "node_b" not in err


TEARDOWN_SCRIPT = """
import sys, time
import rclpy
from rclpy.node import Node
from mixed_coord.nodes import base
from mixed_coord.nodes.loop import WaitLoop

class Stepper(Node):
    def __init__(self):
        super().__init__("stepper")
        self.loop = WaitLoop(self)

    def steps(self):
        yield self.loop.wait(0.01)
        return 0

base.TEARDOWN_DUMP_S = 0.5
if sys.argv[1] == "hang":
    shutdown = rclpy.try_shutdown

    def hung_dds_teardown():
        time.sleep(2.0)
        shutdown()

    rclpy.try_shutdown = hung_dds_teardown
sys.exit(base.run_nodes([(Stepper, None)], []))
"""


@pytest.mark.parametrize("teardown", ["hang", "quick"])
def test_a_process_whose_teardown_hangs_writes_its_stacks_once(ros_env, teardown):
    """Every node ended and reported: a teardown that then takes longer than TEARDOWN_DUMP_S writes each
    thread's stack (where it hangs) to the process's stderr, once, and changes nothing else (exit status 0); a
    quick one writes nothing."""
    import subprocess
    import sys

    p = subprocess.run(
        [sys.executable, "-c", TEARDOWN_SCRIPT, teardown], env=ros_env, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0, p.stderr
    assert 'MIXED_COORD_EXIT {"node": "stepper", "status": 0}' in p.stdout
    if teardown == "hang":
        assert p.stderr.count("Timeout (0:00:00.500000)!") == 1 and "in hung_dds_teardown" in p.stderr, p.stderr
    else:
        assert "Timeout (" not in p.stderr and "Thread 0x" not in p.stderr, p.stderr
