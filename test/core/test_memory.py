"""mixed_coord.core.memory: the limit, the refusal, and the scenario tables' estimate against real sizes."""

import tracemalloc

import pytest

from mixed_coord.core import memory
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.scenario import _shared_reference, load_scenario, scenario_from_dict

GiB, MiB, KiB = 2**30, 2**20, 2**10


@pytest.mark.parametrize(
    "text, want",
    [
        ("1048576", 1048576),
        ("2G", 2 * GiB),
        ("512M", 512 * MiB),
        ("512m", 512 * MiB),
        ("1.5k", 1536),
        ("2GiB", 2 * GiB),
        ("3 MB", 3 * MiB),
        (" 1T ", 2**40),
        ("0.5G", GiB // 2),
    ],
)
def test_sizes_parse_in_powers_of_1024(text, want):
    assert memory.parse_size(text) == want


@pytest.mark.parametrize("text", ["lots", "", "-1", "0", "0.1", "2X", "1.5.5G", "G", "nan", "1e9"])
def test_a_bad_size_names_the_variable(text):
    with pytest.raises(ConfigError) as exc:
        memory.parse_size(text)
    msg = str(exc.value)
    assert msg.startswith("environment: MIXED_COORD_MEMORY_LIMIT: invalid value") and "512M" in msg


def test_the_variable_replaces_the_machine_and_an_empty_one_is_ignored(tmp_path):
    lim = memory.memory_limit({memory.MEMORY_LIMIT_ENV: "64M"})
    assert lim == memory.Limit(64 * MiB, "MIXED_COORD_MEMORY_LIMIT=64M")
    assert memory.available_bytes({memory.MEMORY_LIMIT_ENV: "100"}) == 100
    machine = memory.memory_limit({memory.MEMORY_LIMIT_ENV: "  "})
    assert machine is not None and machine.nbytes > 0 and memory.MEMORY_LIMIT_ENV not in machine.origin


def test_meminfo_is_read_in_kib(tmp_path):
    f = tmp_path / "meminfo"
    f.write_text("MemTotal:       24683536 kB\nMemFree:        23738456 kB\nMemAvailable:   1000 kB\n")
    assert memory._meminfo_available(str(f)) == 1000 * 1024
    f.write_text("MemTotal:       24683536 kB\n")
    assert memory._meminfo_available(str(f)) is None
    assert memory._meminfo_available(str(tmp_path / "missing")) is None


def test_cgroup_room_is_limit_less_usage_less_inactive_cache(tmp_path):
    # cgroup v2: "0::/box", files under ROOT/box
    (tmp_path / "self").write_text("0::/box\n")
    box = tmp_path / "cg" / "box"
    box.mkdir(parents=True)
    (box / "memory.max").write_text("1000000\n")
    (box / "memory.current").write_text("300000\n")
    (box / "memory.stat").write_text("anon 100000\ninactive_file 50000\n")
    assert memory._cgroup_room(str(tmp_path / "cg"), str(tmp_path / "self")) == 1000000 - (300000 - 50000)
    (box / "memory.max").write_text("max\n")
    assert memory._cgroup_room(str(tmp_path / "cg"), str(tmp_path / "self")) is None
    # cgroup v1: "4:memory:/box", files under ROOT/memory/box; an unlimited limit is a huge number
    (tmp_path / "self").write_text("5:cpu:/\n4:memory:/box\n")
    v1 = tmp_path / "cg" / "memory" / "box"
    v1.mkdir(parents=True)
    (v1 / "memory.limit_in_bytes").write_text("2000000\n")
    (v1 / "memory.usage_in_bytes").write_text("500000\n")
    (v1 / "memory.stat").write_text("total_inactive_file 100000\n")
    assert memory._cgroup_room(str(tmp_path / "cg"), str(tmp_path / "self")) == 2000000 - 400000
    (v1 / "memory.limit_in_bytes").write_text("9223372036854771712\n")
    assert memory._cgroup_room(str(tmp_path / "cg"), str(tmp_path / "self")) is None


def test_bytes_are_written_with_three_digits():
    assert memory.format_bytes(38.4 * GiB) == "38.4 GiB"
    assert memory.format_bytes(512 * MiB) == "512 MiB"
    assert memory.format_bytes(1536) == "1.5 KiB"
    assert memory.format_bytes(900) == "900 B"


def test_check_refuses_above_the_safety_fraction_with_one_line_naming_everything():
    est = memory.Estimate("the run").plus("Result arrays", 30 * MiB).plus("reference tables", 10 * MiB)
    assert est.total == 40 * MiB
    lim = memory.Limit(int(57.5 * MiB), "MIXED_COORD_MEMORY_LIMIT=57.5M")
    fits = memory.check(est, lim, "time.steps", 200000)  # 40 MiB + 15 % slack = 80 % of 57.5 MiB
    assert fits.total == 46 * MiB and dict(fits.parts)["allocator slack"] == 6 * MiB
    big = est.plus("messages in flight", 10)
    with pytest.raises(ConfigError) as exc:
        memory.check(big, lim, "time.steps", 200000, "--set time.steps")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg == (
        "--set time.steps: time.steps: invalid value 200000; the run needs about 46 MiB (Result arrays "
        "30 MiB, reference tables 10 MiB, allocator slack 6 MiB, messages in flight 10 B) but 57.5 MiB are "
        "available (MIXED_COORD_MEMORY_LIMIT=57.5M) and at most 80 % of it may be used "
        "(use fewer steps or robots)"
    )
    disk = memory.check(
        big, memory.Limit(10**9, "free disk space at /x"), fraction=memory.DISK_FRACTION, resource="free"
    )
    assert disk is big  # no slack on disk


def test_a_scenario_that_does_not_fit_is_refused_before_its_tables_are_built(monkeypatch):
    monkeypatch.setenv(memory.MEMORY_LIMIT_ENV, "50M")
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as exc:
            load_scenario("paper", {"time.steps": 10**7})
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert exc.value.field == "time.steps" and exc.value.value == 10**7
    assert "building the scenario needs about" in str(exc.value) and "reference tables 2.46 GiB" in str(exc.value)
    assert peak < 20 * MiB  # nothing of the 2.5 GiB was allocated


def traced(fn):
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        out = fn()
        cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return out, peak - base, cur - base


@pytest.mark.parametrize(
    "raw",
    [
        {"time": {"steps": 20000}},
        {
            "time": {"steps": 20000},
            "robots": {"types": "o-u-u-o-u-o-o-u"},
            "communication": {"topology": "ring"},
            "reference": {"formation": {"kind": "line", "frame": "path"}},
        },
        {
            "time": {"steps": 20000},
            "communication": {"loss": {"kind": "bernoulli", "p": 0.2}, "jitter": {"kind": "uniform", "max_s": 0.03}},
        },
        {
            "time": {"steps": 20000},
            "robots": {"types": "u-o"},
            "communication": {"topology": "path"},
            "perturbations": [],
            "reference": {
                "formation": {"kind": "line", "frame": "path"},
                "path": {"kind": "circle", "radius_m": 2.0, "period_s": 40.0},
            },
        },
    ],
)
def test_scenario_tables_are_estimated_within_a_factor_2_and_exactly_what_they_keep(raw):
    _shared_reference.cache_clear()  # a reference another test built would be shared, not built

    def build():
        sc = scenario_from_dict(raw)
        if sc.channels.random:
            _ = sc.channels.realisation  # built here, as a run would
        return sc

    sc, peak, _ = traced(build)
    L = len(sc.topology.links)
    est = memory.scenario_estimate(sc.steps, sc.m, L, sc.channels.random, sc.formation.frame == "path")
    assert peak <= est.total <= 2 * peak, (peak, est.describe())
    ref = sc.reference
    parts = dict(est.parts)
    assert parts["reference tables"] == sum(
        a.nbytes for a in (ref.t, ref.q_ref, ref.qdot_ref, ref.v_ref, ref.omega_ref)
    )
    if sc.channels.random:
        real = sc.channels.realisation
        assert parts["channel realisation"] == real.arrival.nbytes + real.src.nbytes


def test_launch_disk_estimate_is_within_a_factor_1_6_of_the_graph_tests_bags():
    # Measured: lock-step launches of m = 4 robots; 300 steps on the complete graph (12 links) wrote a
    # 400 730-byte bag, 3000 steps on a 3-edge graph (6 links) 3 673 135 bytes.
    for N, L, size in ((300, 12, 400730), (3000, 6, 3673135)):
        bag = dict(memory.bag_estimate(N, 4, L).parts)["bag"] - 2**20
        assert size <= bag <= 1.6 * size, (N, L, bag / size)


def test_two_hundred_million_steps_exceed_this_machine_many_times():
    assert memory.scenario_estimate(2 * 10**8, 4, 12).total > 100 * GiB
