"""Helpers of the ROS graph tests: run ``mixed-coord launch`` as a child, compare with simulate().

Every wait is bounded; every process is stopped by its pid (the launch child
by :class:`rosutil.ChildProcess`, the nodes by the orchestrator, which the
tests then check).
"""

import json
import math
import signal
import sys
from pathlib import Path

import numpy as np

from rosutil import ChildProcess, wait_until

#: real time: how many samples of a failed or killed robot's records may go down with its writer, published but
#: not delivered yet (0.5 s at Ts = 0.01 s; a sample or two on a quiet machine, 17 seen on a loaded one)
LOST_MAX = 50


def write_scenario(path: Path, overrides: dict) -> Path:
    """The paper scenario with ``overrides`` (dotted fields), fully resolved, as YAML at ``path``."""
    from mixed_coord.core.scenario import load_scenario

    path.write_text(load_scenario("paper", overrides).to_yaml())
    return path


class LaunchChild:
    """A ``mixed-coord launch`` child: a :class:`rosutil.ChildProcess` whose description (its output and
    the tail of every node log) survives :meth:`close`, for assertion messages."""

    def __init__(self, out: Path, child: ChildProcess):
        self.out, self.child, self._text = Path(out), child, None

    @property
    def pid(self):
        return self.child.pid

    def wait(self, timeout_s):
        return self.child.wait(timeout_s)

    def describe(self) -> str:
        if self._text is not None:
            return self._text
        text = self.child.describe()
        for log in sorted((self.out / "logs").glob("*.log")):
            tail = log.read_text(errors="replace").splitlines()[-8:]
            text += f"\n--- {log.name} (last lines):\n" + "\n".join(tail)
        return text

    def close(self) -> None:
        if self._text is None:
            self._text = self.describe()
            self.child.close()


def start_launch(out: Path, env: dict, scenario, *args, name="launch") -> LaunchChild:
    argv = [sys.executable, "-m", "mixed_coord.cli", "launch", str(scenario), "--out", str(out), *map(str, args)]
    return LaunchChild(out, ChildProcess(argv, env=env, name=name))


def run_launch(out: Path, env: dict, scenario, *args, timeout_s=120.0):
    """Run a launch to its end; returns (exit status, summary dict or None, the LaunchChild)."""
    child = start_launch(out, env, scenario, *args)
    try:
        rc = child.wait(timeout_s)
    finally:
        child.close()
    return rc, read_json(out / "summary.json"), child


def wait_ready(child, timeout_s=30.0) -> None:
    """Wait until an outside child process (a recorder, fake robots) prints ``READY`` or exits."""
    assert wait_until(lambda: "READY" in child.stdout() or child.proc.poll() is not None, timeout_s), child.describe()


def stop_for_report(child, timeout_s=30.0) -> str:
    """Stop an outside child process with SIGINT and return the last JSON line it printed (its report)."""
    child.proc.send_signal(signal.SIGINT)
    assert wait_until(lambda: child.proc.poll() is not None, timeout_s), child.describe()
    lines = [line for line in child.stdout().splitlines() if line.startswith("{")]
    assert lines, child.describe()
    return lines[-1]


def read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def graph_nodes(out: Path) -> dict:
    """Node name -> entry of ``graph.json`` (pid, argv, returncode ...)."""
    doc = read_json(out / "graph.json") or {"nodes": []}
    return {n["name"]: n for n in doc["nodes"]}


def pid_alive(pid: int) -> bool:
    """True if ``pid`` is a live (not zombie) process."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def assert_no_node_left(out: Path) -> None:
    nodes = graph_nodes(out)
    assert nodes, f"no graph.json in {out}"
    alive = {name: n["pid"] for name, n in nodes.items() if pid_alive(n["pid"])}
    assert not alive, f"node processes still running: {alive}"


def assert_clean_exit(out: Path) -> None:
    """Every process of the run exited by itself with status 0 (no signal was needed); on failure the
    message names each other process with its status, the signals sent and the end of its log."""
    bad = {}
    for name, n in graph_nodes(out).items():
        if n["returncode"] != 0 or n["signals"]:
            try:
                # a process that needed signals may have written its threads' stacks (a teardown that hung)
                tail = Path(n["log"]).read_text(errors="replace").splitlines()[-40 if n["signals"] else -8 :]
            except OSError:
                tail = []
            bad[name] = {"returncode": n["returncode"], "signals": n["signals"], "log": tail}
    assert not bad, json.dumps(bad, indent=1)


def wait_for_log(out: Path, node: str, text: str, timeout_s: float) -> bool:
    log = out / "logs" / f"{node}.log"

    def found():
        try:
            return text in log.read_text(errors="replace")
        except OSError:
            return False

    return bool(wait_until(found, timeout_s))


def assert_equals_simulate(out: Path, compare_received: bool = True) -> None:
    """The launch's result.npz equals simulate() of its scenario.yaml: positions, errors, twists and
    coupling bit for bit, headings modulo 2π to 1e-12, p_form to 1e-12.

    The recorded tracking errors are what the robots share (``RobotAgent.shared``): with world-frame
    sharing a unicycle's (e_x, e_y) is R(θ) e, checked bit for bit in the bag; bag_to_result rotates
    them back, so the Result's errors equal the reference engine's to rounding.
    """
    from mixed_coord.commands.run import summary_for
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate
    from mixed_coord.sim.result import Result

    sc = load_scenario(out / "scenario.yaml")
    ref = simulate(sc)
    got = Result.load(out / "result.npz")
    assert got.meta["status"] == "completed", got.meta
    assert got.q.shape == ref.q.shape
    np.testing.assert_array_equal(got.q[..., :2], ref.q[..., :2])
    dth = (got.q[..., 2] - ref.q[..., 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(dth)) <= 1e-12
    np.testing.assert_array_equal(got.q_ref[..., :2], ref.q_ref[..., :2])
    if sc.sharing == "as-measured":
        np.testing.assert_array_equal(got.e, ref.e)
    else:  # recorded as shared, R(θ) e, and rotated back by bag_to_result
        np.testing.assert_allclose(got.e, ref.e, rtol=0, atol=1e-12)
        from mixed_coord.bag.reader import open_bag
        from mixed_coord.core.step import shared_errors

        sent = shared_errors(ref.e, ref.q[..., 2], sc.body_frame[None, :], sc.sharing)
        for msg in open_bag(out / "bag", [f"/robot_{i + 1}/tracking_error" for i in range(sc.m)]):
            te = msg.message
            assert (te.e_x, te.e_y) == tuple(sent[te.sample_index, te.robot_id - 1])
    np.testing.assert_array_equal(got.twists, ref.twists)
    np.testing.assert_array_equal(got.coupling, ref.coupling)
    np.testing.assert_allclose(got.inputs, ref.inputs, rtol=0, atol=1e-12)
    if compare_received:
        np.testing.assert_array_equal(got.received, ref.received)
    s = read_json(out / "summary.json")
    assert abs(s["p_form"] - summary_for(sc, ref)["p_form"]) <= 1e-12
    assert abs(s["graph"]["p_form"] - summary_for(sc, ref)["p_form"]) <= 1e-12
