"""Lock-step runs of the ROS graph equal the in-process reference engine, and the relay delays by d samples.

Each scenario runs once (module fixture) through ``mixed-coord launch`` in a
private ROS domain; the tests compare its result.npz with ``simulate()`` of
the same scenario file, read its bag, and check that every node process is gone.
"""

import json
import os
import signal

import pytest

from graph_util import (
    assert_clean_exit,
    assert_equals_simulate,
    assert_no_node_left,
    graph_nodes,
    run_launch,
    write_scenario,
)
from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros

STEPS = 300

SCENARIOS = {
    # tau = 0: same-sample values; all four robot models, with input limits; a drive-away inside the run
    "uomc-complete-tau0": {
        "robots.types": "u-o-m-c",
        "communication.topology": "complete",
        "communication.tau_s": 0.0,
        "models.carlike": {"steering_max_rad": 0.7, "steering_rate_max_radps": 3.0, "v_max_mps": 1.0},
        "models.mecanum": {"wheel_speed_max_radps": 20.0},
        "perturbations": [
            {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0.0, 0.0]}
        ],
    },
    # tau = 0.5 Ts: d = 1; platoon on a ring; a push
    "ouuo-ring-tau5ms-platoon": {
        "robots.types": "o-u-u-o",
        "communication.topology": "ring",
        "communication.tau_s": 0.005,
        "reference.formation": {"kind": "platoon"},
        "perturbations": [
            {"kind": "push", "robot": 3, "start_step": 80, "stop_step": 140, "velocity_mps": [0.2, -0.1]}
        ],
    },
    # tau = 3 Ts (d = 3), one link pair at d = 5, world-frame sharing, a star
    "uuoo-star-tau30ms-world": {
        "robots.types": "u-u-o-o",
        "communication.topology": "star",
        "communication.tau_s": 0.03,
        "communication.link_tau_s": [{"between": [1, 2], "tau_s": 0.05}],
        "coupling.sharing": "world-frame",
        "perturbations": [
            {"kind": "drive-away", "robot": 4, "start_step": 150, "stop_step": 220, "twist": [0.5, 0.0, 0.0]}
        ],
    },
    # consensus coupling over a jittered, lossy, reordering channel (seeded): the relay follows the same
    # realisation as the in-process engines
    "ouuo-complete-consensus-channels": {
        "robots.types": "o-u-u-o",
        "communication.topology": "complete",
        "coupling.law": "consensus",
        "communication.tau_s": 0.01,
        "communication.jitter": {"kind": "uniform", "max_s": 0.04},
        "communication.loss": {"kind": "gilbert-elliott", "p_good_bad": 0.1, "p_bad_good": 0.4},
        "communication.seed": 11,
        "perturbations": [
            {"kind": "drive-away", "robot": 3, "start_step": 60, "stop_step": 120, "twist": [0.5, 0.0, 0.0]}
        ],
    },
    # saturated consensus, Bernoulli loss, the predict stale-data policy (values the law uses are
    # predicted, so only the states are compared with simulate(), not the held raw values)
    "uoou-ring-saturated-predict": {
        "robots.types": "u-o-o-u",
        "communication.topology": "ring",
        "coupling.law": "consensus-saturated",
        "communication.tau_s": 0.02,
        "communication.loss": {"kind": "bernoulli", "p": 0.3},
        "communication.stale": {"policy": "predict"},
        "communication.seed": 5,
        "perturbations": [{"kind": "push", "robot": 1, "start_step": 50, "stop_step": 100, "velocity_mps": [0.0, 0.3]}],
    },
}
#: scenarios whose held raw values differ from the values the laws used (a stale-data policy acts)
POLICY_ACTS = {"uoou-ring-saturated-predict"}


@pytest.fixture(scope="module")
def lockstep_runs(ros_env, tmp_path_factory):
    """name -> output folder of a finished lock-step launch (each in its own ROS domain)."""
    out = {}
    base = int(ros_env["ROS_DOMAIN_ID"])
    for n, (name, over) in enumerate(SCENARIOS.items()):
        folder = tmp_path_factory.mktemp(name)
        scenario = write_scenario(folder / "input.yaml", {"time.steps": STEPS, **over})
        env = dict(ros_env, ROS_DOMAIN_ID=str(100 + (base - 100 + 31 * (n + 1)) % 101))
        rc, summary, child = run_launch(folder / "run", env, scenario, "--timeout", 20, timeout_s=150)
        assert rc == 0, child.describe()
        out[name] = folder / "run"
    return out


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_lockstep_equals_simulate(lockstep_runs, name):
    assert_equals_simulate(lockstep_runs[name], compare_received=name not in POLICY_ACTS)


@pytest.mark.parametrize("name", ["ouuo-complete-consensus-channels", "uoou-ring-saturated-predict"])
def test_relay_delivers_the_seeded_channel_realisation(lockstep_runs, name):
    """Through the relay, message k of link j -> i arrives at exactly the sample the in-process realisation
    says, lost messages never arrive, and every other one does (identical seeds, identical deliveries)."""
    from mixed_coord.bag.reader import open_bag
    from mixed_coord.core.scenario import load_scenario

    out = lockstep_runs[name]
    sc = load_scenario(out / "scenario.yaml")
    real = sc.channels.realisation
    assert sc.channels.random and (real.arrival < 0).any()
    got = set()
    for i in range(sc.m):
        for msg in open_bag(out / "bag", topics=[f"/robot_{i + 1}/neighbour_errors"]):
            n = int(msg.message.sample_index)
            for x in msg.message.errors:
                li = sc.topology.link_index(i, int(x.robot_id) - 1)
                got.add((li, int(x.sample_index), n))
    want = {
        (li, k, int(real.arrival[li, k]))
        for li in range(len(sc.topology.links))
        for k in range(STEPS)
        if 0 <= real.arrival[li, k] < STEPS
    }
    assert got == want


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_orchestrator_leaves_no_process(lockstep_runs, name):
    out = lockstep_runs[name]
    assert_no_node_left(out)
    nodes = graph_nodes(out)
    assert sorted(nodes) == ["delay_relay", "robot_1", "robot_2", "robot_3", "robot_4", "supervisor"]
    # a clean run: every node finished by itself, nothing needed a signal
    assert_clean_exit(out)


def test_summary_and_counters(lockstep_runs):
    out = lockstep_runs["uomc-complete-tau0"]
    s = json.loads((out / "summary.json").read_text())
    g = s["graph"]
    assert g["status"] == "completed" and g["samples"] == STEPS + 1 and g["samples_per_s"] > 0
    for i in range(1, 5):
        st = g["nodes"][f"robot_{i}"]["stats"]
        # complete graph, d = 0: three neighbours deliver every sample 0..N-1
        assert st["accepted"] == 3 * STEPS and st["rejected"] == 0 and st["dropped"] == 0, st
    relay = g["nodes"]["delay_relay"]["stats"]
    assert relay["published"] == 4 * STEPS and sum(relay["rejected_by_sender"].values()) == 0


def test_relay_delays_by_exactly_d_samples(lockstep_runs):
    """Every NeighbourErrors of sample n carries sender j's sample n - d_ij, one message per receiver and sample."""
    from mixed_coord.bag.reader import open_bag
    from mixed_coord.core.scenario import load_scenario

    out = lockstep_runs["uuoo-star-tau30ms-world"]
    sc = load_scenario(out / "scenario.yaml")
    topo = sc.topology
    d = {lk: int(n) for lk, n in zip(topo.links, sc.link_delay_steps)}
    assert d[(0, 1)] == d[(1, 0)] == 5 and d[(0, 2)] == 3
    for i in range(sc.m):
        topic = f"/robot_{i + 1}/neighbour_errors"
        msgs = [b.message for b in open_bag(out / "bag", topics=[topic])]
        assert [int(mm.sample_index) for mm in msgs] == list(range(STEPS))
        for mm in msgs:
            n = int(mm.sample_index)
            assert mm.receiver == i + 1
            got = {int(x.robot_id) - 1: int(x.sample_index) for x in mm.errors}
            want = {j: n - d[(i, j)] for j in topo.neighbours(i) if n - d[(i, j)] >= 0}
            assert got == want, (topic, n, got, want)
            for x in mm.errors:
                assert x.frame == 1 and x.header.frame_id == "map"  # world-frame sharing


def test_external_subscriber_receives_documented_types(graph_env, tmp_path):
    """A separate plain rclpy process, subscribed best-effort like rviz, gets the graph's topics and types."""
    topics = {
        "/robot_1/odom": "nav_msgs/msg/Odometry",
        "/robot_1/cmd_vel": "geometry_msgs/msg/TwistStamped",
        "/robot_1/reference": "geometry_msgs/msg/PoseStamped",
        "/robot_1/coupling": "geometry_msgs/msg/Vector3Stamped",
        "/robot_2/tracking_error": "mixed_coord_msgs/msg/TrackingError",
        "/robot_2/neighbour_errors": "mixed_coord_msgs/msg/NeighbourErrors",
        "/formation/metrics": "mixed_coord_msgs/msg/FormationMetrics",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    # long enough (~10 s at the graph's speed) for the listener's discovery to match every writer: the
    # graph waits for its own nodes only
    scenario = write_scenario(
        tmp_path / "input.yaml", {"time.steps": 4000, "robots.types": "u-u-o-o", "perturbations": []}
    )
    spec = [f"{t}={ty}" for t, ty in topics.items()]
    with start_python("nodes/topic_listener.py", 90, *spec, env=graph_env, name="listener") as listener:
        assert wait_until(lambda: "READY" in listener.stdout() or listener.proc.poll() is not None, 30), (
            listener.describe()
        )
        rc, summary, child = run_launch(tmp_path / "run", graph_env, scenario, timeout_s=150)
        assert rc == 0, child.describe()
        assert listener.wait(timeout_s=30) == 0, listener.describe()
        got = {}
        for line in listener.stdout().splitlines():
            if line.startswith("{"):
                item = json.loads(line)
                got[item["topic"]] = item
    assert sorted(got) == sorted(topics)
    for topic, ty in topics.items():
        assert got[topic]["type"] == ty
    odom = got["/robot_1/odom"]["msg"]
    assert odom["header"]["frame_id"] == "map" and odom["child_frame_id"] == "robot_1/base_link"
    q = odom["pose"]["pose"]["orientation"]
    assert q["x"] == 0.0 and q["y"] == 0.0 and abs(q["z"] ** 2 + q["w"] ** 2 - 1.0) < 1e-12
    te = got["/robot_2/tracking_error"]["msg"]
    assert te["robot_id"] == 2 and te["frame"] == 0 and te["header"]["frame_id"] == "robot_2/base_link"
    ref = got["/robot_1/reference"]["msg"]
    assert ref["header"]["frame_id"] == "map"
    assert got["/robot_1/coupling"]["msg"]["header"]["frame_id"] == "robot_1/base_link"
    fm = got["/formation/metrics"]["msg"]
    assert fm["pair_i"] == [1, 1, 1, 2, 2, 3] and fm["pair_j"] == [2, 3, 4, 3, 4, 4]
    assert_no_node_left(tmp_path / "run")
    assert os.path.isdir(tmp_path / "run" / "bag")


@pytest.mark.parametrize("name", ["uomc-complete-tau0", "ouuo-ring-tau5ms-platoon"])
def test_bag_analyze_equals_the_supervisor_and_the_in_process_run(lockstep_runs, name):
    """`mixed-coord bag analyze` of a recorded graph bag: the supervisor's published numbers and simulate()'s."""
    import math

    from mixed_coord.bag.analyze import analyze_bag
    from mixed_coord.bag.reader import open_bag
    from mixed_coord.core.metrics import coupling_power, lyapunov, p_form
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate

    out = lockstep_runs[name]
    rep = analyze_bag(out / "bag")
    published = [m.message for m in open_bag(out / "bag", ["/formation/metrics"])]
    assert len(published) == STEPS + 1
    last = published[-1]
    assert math.isclose(rep["p_form"], last.p_form, rel_tol=1e-12)
    sc = load_scenario(str(out / "scenario.yaml"))
    ref = simulate(sc)
    assert math.isclose(rep["p_form"], p_form(ref.q, ref.q_ref, sc.metric_pairs), rel_tol=1e-12)
    V = lyapunov(ref.e)
    phi = coupling_power(ref.e[:-1], ref.coupling)
    for k in (0, STEPS // 2, STEPS - 1):
        assert math.isclose(published[k].lyapunov_v, V[k], rel_tol=1e-12, abs_tol=1e-15)
        assert math.isclose(published[k].coupling_power, phi[k], rel_tol=1e-9, abs_tol=1e-15)


def test_decimated_visualisation_topics_leave_the_bag_complete(graph_env, tmp_path):
    """--viz-every 7: robots publish odom, reference, cmd_vel and coupling at samples 0, 7, 14 ... only;
    the bag, fed by the robots' sample records, still holds every sample and equals simulate()."""
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": STEPS, "perturbations": []})
    rc, summary, child = run_launch(tmp_path / "run", graph_env, scenario, "--viz-every", 7, timeout_s=150)
    assert rc == 0, child.describe()
    assert_equals_simulate(tmp_path / "run")
    for i in range(1, 5):
        assert summary["graph"]["nodes"][f"robot_{i}"]["stats"]["viz_samples"] == STEPS // 7 + 1
    assert_no_node_left(tmp_path / "run")


def _sockets(pid: int) -> tuple[set, set]:
    """(local UDP (address, port) of every socket process ``pid`` holds, the /dev/shm files it maps)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    udp = set()
    for table in ("udp", "udp6"):
        with open(f"/proc/{pid}/net/{table}") as fh:
            for line in fh.readlines()[1:]:
                cols = line.split()
                if cols[9] in inodes:
                    addr, port = cols[1].split(":")
                    if table == "udp":  # little-endian hex IPv4
                        addr = ".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0))
                    udp.add((addr, int(port, 16)))
    with open(f"/proc/{pid}/maps") as fh:
        shm = {line.split()[-1] for line in fh if "/dev/shm/fastrtps" in line}
    return udp, shm


def test_graph_traffic_stays_on_loopback_udp(graph_env, tmp_path):
    """Every node's DDS sockets are UDP bound to 127.0.0.1 (nothing can be sent to or received from another
    host), none maps Fast DDS shared memory, and the run still equals the in-process engine."""
    from graph_util import start_launch, wait_for_log

    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 3000, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--timeout", 60)
    try:
        assert wait_for_log(out, "supervisor", "are ready; running", 120), child.describe()
        nodes = graph_nodes(out)
        # the clock master held while the sockets are read: every node waits for its next /clock and so stays
        # (a loaded machine could otherwise let the run end under the inspection; the bag's samples are no
        # sign of a run in progress, they show once a chunk is written)
        os.kill(nodes["supervisor"]["pid"], signal.SIGSTOP)
        try:
            seen = {name: _sockets(node["pid"]) for name, node in nodes.items()}
        finally:
            os.kill(nodes["supervisor"]["pid"], signal.SIGCONT)
        assert len(seen) == 6
        for name, (udp, shm) in seen.items():
            assert udp and {a for a, _ in udp} == {"127.0.0.1"}, (name, udp)
            assert not shm, (name, shm)
        assert child.wait(180) == 0, child.describe()
    finally:
        child.close()
    assert_no_node_left(out)
    assert_equals_simulate(out)
