import math

import numpy as np
import pytest
import yaml

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.resources import config_dir
from mixed_coord.core.scenario import DEFAULTS, load_scenario, scenario_from_dict


def test_paper_preset_is_the_spec():
    sc = load_scenario("paper")
    assert sc.m == 4 and sc.type_string == "o-u-u-o" and sc.topology.name == "complete"
    assert sc.formation.name == "triangle" and sc.tau_s == 0.0 and sc.link_delay_steps == (0,) * 12
    assert (sc.ts_s, sc.steps) == (0.01, 6000)
    assert sc.unicycle_gains == (0.4, 100.0, 0.5) and sc.omni_gains == (2.0, 1.0, 1.0)
    assert set(sc.topology.gains) == {(0.06, 10.0)}
    assert sc.models[0].alpha_rad == math.pi / 3 and sc.models[0].L_m == 0.2
    assert sc.path.omega_radps == 2 * math.pi / 60
    assert [(p.robot, p.start_step, p.stop_step, p.twist) for p in sc.perturbations] == [
        (1, 1500, 1700, (0.5, 0.0, 0.0)),
        (3, 3500, 3700, (0.5, 0.0, 0.0)),
    ]
    q0 = sc.initial_state()
    assert np.allclose(q0[:, :2] - sc.reference.q_ref[0, :, :2], [[0.1, -0.1], [-0.1, 0.1], [0.1, 0.1], [-0.1, -0.1]])
    assert q0[0, 2] == 0.0 and q0[1, 2] == sc.reference.q_ref[0, 1, 2]


def test_shipped_file_equals_the_built_in_defaults():
    from_file = load_scenario(str(config_dir() / "paper.yaml"))
    from_defaults = scenario_from_dict({})
    assert from_file.data == from_defaults.data


def test_show_output_loads_back_to_the_same_scenario(tmp_path):
    sc = load_scenario(
        "paper",
        {
            "robots.types": "u-o-o-u",
            "communication.topology": "ring",
            "communication.tau_s": 0.005,
            "reference.formation": {"kind": "platoon"},
        },
    )
    f = tmp_path / "s.yaml"
    f.write_text(sc.to_yaml())
    again = load_scenario(str(f))
    assert again.data == sc.data and again.topology == sc.topology and again.formation == sc.formation


def test_overrides_and_generated_topologies_for_any_m():
    sc = load_scenario(
        "paper",
        {
            "robots.types": ["unicycle"] * 6,
            "communication.topology": "ring",
            "robots.initial_offsets_m": [[0.05, 0.0]] * 6,
            "reference.formation": {"kind": "circle", "radius_m": 0.7},
        },
    )
    assert sc.m == 6 and len(sc.topology.links) == 12 and len(sc.initial_offsets_m) == 6
    # A file that gives no offsets repeats the spec's four for any m.
    sc = scenario_from_dict({"robots": {"types": "u-u-o-o-u"}, "reference": {"formation": {"kind": "wedge"}}})
    assert sc.initial_offsets_m[4] == (0.1, -0.1)


BAD = [
    ({"time": {"ts": 0.01}}, "time.ts", "did you mean 'ts_s'"),
    ({"tme": {}}, "tme", "did you mean 'time'"),
    ({"robots": {"types": "u-x-o-o"}}, "robots.types", "robot 2's type 'x' is unknown"),
    ({"robots": {"types": ["unicycle", "omni"]}}, "robots.types[1]", "did you mean 'omni3'"),
    ({"communication": {"topology": "rign"}}, "communication.topology", "did you mean 'ring'"),
    ({"gains": {"unicycle": {"k_x": 0.0}}}, "gains.unicycle.k_x", "must be > 0"),
    ({"gains": {"omni": {"k_y": -1}}}, "gains.omni.k_y", "must be > 0"),
    ({"gains": {"omni": {"k_th": 1}}}, "gains.omni.k_th", "did you mean 'k_theta'"),
    ({"coupling": {"k_y": -10}}, "coupling.k_y", ">= 0"),
    ({"models": {"omni3": {"alpha_rad": 0.0}}}, "models.omni3.alpha_rad", "must not be 0 or pi"),
    ({"models": {"omni3": {"alpha_rad": math.pi}}}, "models.omni3.alpha_rad", "must not be 0 or pi"),
    ({"models": {"omni3": {"L_m": 0.0}}}, "models.omni3.L_m", "> 0"),
    ({"models": {"unicycle": {"v_max_mps": -1.0}}}, "models.unicycle.v_max_mps", "> 0"),
    ({"time": {"ts_s": 0.0}}, "time.ts_s", "must be > 0"),
    ({"time": {"ts_s": -0.01}}, "time.ts_s", "must be > 0"),
    ({"time": {"steps": 0}}, "time.steps", "must be > 0"),
    ({"time": {"steps": 10.5}}, "time.steps", "integer"),
    ({"communication": {"tau_s": -0.001}}, "communication.tau_s", ">= 0"),
    ({"communication": {"tau_s": float("nan")}}, "communication.tau_s", "finite"),
    ({"time": {"ts_s": float("inf")}}, "time.ts_s", "finite"),
    ({"gains": {"unicycle": {"k_y": float("nan")}}}, "gains.unicycle.k_y", "finite"),
    (
        {"communication": {"topology": {"robots": 4, "edges": [[1, 5]]}}},
        "communication.topology.edges[0].between[1]",
        "must name a robot 1..4",
    ),
    (
        {"communication": {"topology": {"robots": 4, "edges": [[2, 2]]}}},
        "communication.topology.edges[0]",
        "self-loops",
    ),
    (
        {"communication": {"topology": {"robots": 3, "edges": []}}},
        "communication.topology.robots",
        "the scenario has 4 robots",
    ),
    ({"robots": {"initial_offsets_m": [[0, 0]] * 3}}, "robots.initial_offsets_m", "list of 4"),
    (
        {
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 5900, "stop_step": 6100, "twist": [0.5, 0, 0]}
            ]
        },
        "perturbations[0].stop_step",
        "inside the run",
    ),
    (
        {
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": -1, "stop_step": 10, "twist": [0.5, 0, 0]}
            ]
        },
        "perturbations[0].start_step",
        "inside the run",
    ),
    (
        {"perturbations": [{"kind": "drive-away", "robot": 7, "start_step": 1, "stop_step": 10, "twist": [0.5, 0, 0]}]},
        "perturbations[0].robot",
        "1..4",
    ),
    (
        {
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 1, "stop_step": 10, "twist": [0.5, 0.2, 0]}
            ]
        },
        "perturbations[0].twist",
        "unicycle",
    ),
    ({"perturbations": [{"kind": "kick", "robot": 2}]}, "perturbations[0].kind", "drive-away"),
    (
        {"reference": {"path": {"kind": "line", "velocity_mps": [0.0, 0.0]}}},
        "reference",
        "robot 2's reference speed is 0 m/s at t = 0.0000 s",
    ),
    ({"reference": {"path": {"kind": "figure8"}}}, "reference.path.kind", "did you mean 'figure_eight'"),
    ({"reference": {"path": {"kind": "circle", "radius": 1}}}, "reference.path.radius", "did you mean 'radius_m'"),
    ({"reference": {"formation": {"kind": "triangle", "lag_s": 2}}}, "reference.formation.lag_s", "unknown key"),
    ({"coupling": {"sharing": "world"}}, "coupling.sharing", "did you mean 'world-frame'"),
    ({"schema_version": 7}, "schema_version", "reads schema_version 1"),
    (
        {"communication": {"link_tau_s": [{"between": [1, 2], "tau_s": -1}]}},
        "communication.link_tau_s[0].tau_s",
        ">= 0",
    ),
]


@pytest.mark.parametrize("raw, field, msg", BAD, ids=[b[1] + ":" + b[2][:20] for b in BAD])
def test_bad_scenarios_name_field_value_and_what_is_allowed(raw, field, msg):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(raw, "bad.yaml")
    text = str(exc.value)
    assert exc.value.field == field, text
    assert msg in text and text.startswith("bad.yaml: ") and "invalid value" in text


def test_ring_topology_file_relative_to_the_scenario(tmp_path):
    (tmp_path / "topo.yaml").write_text(yaml.safe_dump({"robots": 4, "edges": [[1, 2], [3, 4]], "name": "mine"}))
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"communication": {"topology": "topo.yaml"}}))
    sc = load_scenario(str(tmp_path / "s.yaml"))
    assert sc.topology.name == "mine" and sc.topology.edges() == [(0, 1), (2, 3)]
    (tmp_path / "s2.yaml").write_text(yaml.safe_dump({"communication": {"topology": "nope.yaml"}}))
    with pytest.raises(ConfigError, match="no such topology file"):
        load_scenario(str(tmp_path / "s2.yaml"))


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="not a built-in scenario"):
        load_scenario("no-such-scenario")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_scenario(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("time: {ts_s: 0.01\nrobots: [")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_scenario(str(bad))
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_scenario(str(lst))


def test_defaults_are_complete_sections():
    assert list(DEFAULTS) == [
        "schema_version",
        "name",
        "robots",
        "models",
        "time",
        "reference",
        "gains",
        "coupling",
        "communication",
        "perturbations",
        "safety",
        "metrics",
    ]


def test_yaml_1_2_exponent_floats_load_like_their_decimals(tmp_path):
    # PyYAML's YAML 1.1 reads '5e-3' as a string; the scenario loader reads YAML 1.2 floats.
    f = tmp_path / "exp.yaml"
    f.write_text(
        "time: {ts_s: 1e-2, steps: 6e3}\ncommunication: {tau_s: 5e-3}\n"
        "gains:\n  unicycle: {k_y: 1E+2}\ncoupling: {k_x: 6e-2}\n"
    )
    g = tmp_path / "dec.yaml"
    g.write_text(
        "time: {ts_s: 0.01, steps: 6000}\ncommunication: {tau_s: 0.005}\n"
        "gains:\n  unicycle: {k_y: 100.0}\ncoupling: {k_x: 0.06}\n"
    )
    a, b = load_scenario(str(f)), load_scenario(str(g))
    assert a == b and a.data == b.data
    assert (a.ts_s, a.steps, a.tau_s, a.unicycle_gains[1]) == (0.01, 6000, 0.005, 100.0)
    assert isinstance(a.steps, int) and a.link_delay_steps == (1,) * 12  # tau = 0.5 Ts rounds to 1 sample


def test_a_window_outside_the_run_says_how_to_proceed():
    with pytest.raises(ConfigError) as exc:
        load_scenario("paper", {"time.steps": 1000})
    text = str(exc.value)
    assert exc.value.field == "perturbations[0].start_step" and "0 <= start < stop <= 1000" in text
    assert "--set 'perturbations=[]'" in text
    # The example moves this drive-away (robot 2, twist 0.5 m/s) inside the run: [250, 450).
    assert (
        "--set 'perturbations=[{kind: drive-away, robot: 2, start_step: 250, stop_step: 450, twist: [0.5, 0.0, 0.0]}]'"
    ) in text
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(
            {
                "time": {"steps": 3},
                "perturbations": [
                    {"kind": "push", "robot": 1, "start_step": 2, "stop_step": 9, "velocity_mps": [0.1, -0.2]}
                ],
            }
        )
    assert (
        "start_step: 0, stop_step: 3, velocity_mps: [0.1, -0.2]" in str(exc.value)
        and exc.value.field == "perturbations[0].stop_step"
    )
