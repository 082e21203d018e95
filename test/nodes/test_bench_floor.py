"""The lock-step message pattern alone (``mixed-coord bench``'s floor): every message of every sample arrives,
and the benchmark sets the graph's rate against it."""

import statistics

import pytest

from mixed_coord.benchmarks import ratios
from mixed_coord.nodes.bench import _floor_entry, _lockstep_entry, graph_cpu_ms_per_sample, overrun_rate
from mixed_coord.nodes.bench_floor import expected_counts, floor_rate


def test_the_pattern_delivers_every_message_of_every_sample(graph_env, monkeypatch):
    for key, value in graph_env.items():
        monkeypatch.setenv(key, value)
    # the relay starts 4 s after the others: sample 0 waits until every endpoint has matched its peers (a
    # supervisor that started on its own view of the graph lost sample 0's errors at a late relay, and stopped)
    f = floor_rate(5, 2, 40, timeout_s=60.0, domain=int(graph_env["ROS_DOMAIN_ID"]), late=("relay", 4.0))
    # relay, containers of robots 1-2, 3-4, 5, supervisor: each took what 41 samples of 5 robots send it
    assert f["counts"] == [
        {"tracking_error": 205},
        {"clock": 41, "neighbour_errors": 82},
        {"clock": 41, "neighbour_errors": 82},
        {"clock": 41, "neighbour_errors": 41},
        {"record": 205, "tracking_error": 205, "done": 41},
    ]
    assert f["counts"][1] == expected_counts(5, (1, 2), "container", 40)
    assert f["complete"] and f["samples_per_s"] > 0
    assert set(f["cpu_ms_per_sample"]) == {"supervisor", "relay", "containers"}
    assert f["cpu_ms_per_sample_all"] == pytest.approx(sum(f["cpu_ms_per_sample"].values()), rel=1e-12)


def test_the_benchmark_sets_the_graph_against_its_pattern():
    runs = [
        {
            "complete": True,
            "samples_per_s": r,
            "cpu_ms_per_sample": {"supervisor": c, "relay": 1.0},
            "cpu_ms_per_sample_all": c + 1,
        }
        for r, c in ((500.0, 1.0), (600.0, 3.0), (400.0, 2.0))
    ] + [{"complete": False, "samples_per_s": 9000.0}, {"error": "launch failed"}]
    floor = _floor_entry(16, 8, 600, runs)
    assert floor["samples_per_s"] == 500.0 and floor["rates"] == [500.0, 600.0, 400.0]
    assert floor["cpu_ms_per_sample"] == {"supervisor": 2.0, "relay": 1.0} and floor["cpu_ms_per_sample_all"] == 3.0
    assert floor["runs"] == 5 and floor["failed"] == 2
    graph = {"engine": "ros-lockstep", "m": 16, "robots_per_process": 8, "samples_per_s": 125.0}
    other = {"engine": "ros-lockstep", "m": 16, "robots_per_process": 1, "samples_per_s": 60.0}
    assert ratios([floor, other, graph]) == {"ros-lockstep m=16 K=8 / its message pattern alone (ros-floor)": 0.25}
    none = _floor_entry(16, 8, 600, [{"error": "launch failed"}])
    assert none["error"] == "launch failed" and "samples_per_s" not in none


def test_the_graphs_cpu_per_sample_counts_each_process_once():
    def node(pid, cpu):
        return {"pid": pid, "stats": {"cpu_run_s": cpu}}

    # a container's two robots report their one process's CPU; the supervisor and the relay have their own
    graph = {
        "samples": 400,
        "samples_per_s": 100.0,
        "wall_s": 4.0,
        "launch_s": 9.0,
        "start_s": 2.0,
        "load": 1.0,
        "nodes": {
            "supervisor": node(10, 1.0),
            "delay_relay": node(11, 0.6),
            "robot_1": node(12, 2.4),
            "robot_2": node(12, 2.4),
        },
    }
    assert graph_cpu_ms_per_sample(graph) == 1000.0 * (1.0 + 0.6 + 2.4) / 400
    assert graph_cpu_ms_per_sample({"samples": 400, "nodes": {"supervisor": {"pid": 10}}}) is None
    faster = {**graph, "samples": 800}
    entry = _lockstep_entry(16, 2, 399, [graph, faster, {"error": "x"}])
    assert entry["cpu_ms_per_sample_all"] == statistics.median([10.0, 5.0]) and entry["failed"] == 1


def test_real_time_rates_are_shares_of_the_robots_ticks():
    def robot(samples, overruns, late):
        return {"stats": {"samples": samples, "overruns": overruns, "late_commands": late}}

    graph = {
        "nodes": {"robot_1": robot(1001, 10, 30), "robot_2": robot(1001, 0, 2), "supervisor": robot(1001, 500, 500)}
    }
    assert overrun_rate(graph) == 10 / 2002  # the supervisor's ticks are not robot ticks
    assert overrun_rate(graph, "late_commands") == 32 / 2002
