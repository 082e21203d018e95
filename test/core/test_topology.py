import warnings

import pytest

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.resources import config_dir
from mixed_coord.core.topology import (
    PAPER_TOPOLOGY_IDS,
    TOPOLOGIES,
    AsymmetricGainsWarning,
    generate,
    load_topology_file,
    topology_from_dict,
)

G = (0.06, 10.0)


def test_generators_for_the_paper_and_any_m():
    assert generate("complete", 4, G).edges() == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    assert generate("path", 4, G).edges() == [(0, 1), (1, 2), (2, 3)]
    assert generate("ring", 4, G).edges() == [(0, 1), (0, 3), (1, 2), (2, 3)]
    assert generate("star", 4, G).edges() == [(0, 1), (0, 2), (0, 3)]
    assert generate("pairs", 4, G).edges() == [(0, 1), (2, 3)]
    assert generate("cross-pairs", 4, G).edges() == [(0, 2), (1, 3)]
    assert generate("none", 4, G).edges() == []
    assert len(generate("complete", 9, G).edges()) == 36
    assert len(generate("ring", 1024, G).edges()) == 1024
    ring = generate("ring", 6, G)
    assert ring.neighbours(0) == [1, 5] and len(ring.links) == 12 and ring.is_symmetric


@pytest.mark.parametrize("name", list(PAPER_TOPOLOGY_IDS))
def test_shipped_files_equal_the_generators(name):
    f = load_topology_file(config_dir() / "topologies" / f"{name}.yaml", G, 4)
    g = generate(name, 4, G)
    assert (f.links, f.gains, f.name) == (g.links, g.gains, g.name)


def test_every_named_topology_is_registered():
    assert set(TOPOLOGIES.names()) == set(PAPER_TOPOLOGY_IDS)


def test_per_edge_gains_and_directed_links():
    t = topology_from_dict({"robots": 3, "edges": [{"between": [1, 2], "k_x": 0.5, "k_y": 2.0}, [2, 3]]}, G)
    kx, ky = t.gain_matrices()
    assert kx[0, 1] == kx[1, 0] == 0.5 and ky[1, 2] == ky[2, 1] == 10.0 and kx[0, 2] == 0


def test_asymmetric_gains_refused_unless_allowed():
    cfg = {"robots": 2, "links": [{"to": 1, "from": 2, "k_x": 0.1, "k_y": 1.0}]}
    with pytest.raises(ConfigError, match="must be symmetric.*allow_asymmetric"):
        topology_from_dict(cfg, G)
    with pytest.warns(AsymmetricGainsWarning, match="Theorem 1 no longer applies"):
        t = topology_from_dict({**cfg, "allow_asymmetric": True}, G)
    assert t.links == ((0, 1),)


@pytest.mark.parametrize(
    "cfg, field, msg",
    [
        ({"robots": 3, "edges": [[1, 1]]}, "edges[0]", "self-loops"),
        ({"robots": 3, "edges": [[1, 4]]}, "edges[0].between[1]", "must name a robot 1..3"),
        ({"robots": 3, "edges": [[1, 2], [2, 1]]}, "edges[1]", "listed twice"),
        ({"robots": 3, "edges": [{"between": [1, 2], "k_y": -1.0}]}, "edges[0].k_y", ">= 0"),
        ({"robots": 3, "edges": [{"between": [1, 2], "kx": 1.0}]}, "edges[0].kx", "did you mean 'k_x'"),
        ({"robots": 0}, "robots", "> 0"),
        ({"robots": 3, "edgse": []}, "edgse", "did you mean 'edges'"),
        ({"robots": 3, "edges": [{"between": [1, 2], "k_x": float("nan")}]}, "edges[0].k_x", "finite"),
    ],
)
def test_bad_topologies_name_field_and_value(cfg, field, msg):
    with pytest.raises(ConfigError, match=msg) as exc:
        topology_from_dict(cfg, G, field="topo")
    assert exc.value.field == f"topo.{field}"


def test_robot_count_must_match_the_scenario():
    with pytest.raises(ConfigError, match="the scenario has 5 robots"):
        topology_from_dict({"robots": 4, "edges": []}, G, m=5)


def test_no_warning_for_symmetric_files():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        generate("complete", 5, G)


def test_topology_file_gains_in_exponent_form(tmp_path):
    # '2e0' is a YAML 1.2 float (a string to PyYAML's YAML 1.1 loader).
    f = tmp_path / "t.yaml"
    f.write_text("robots: 3\nedges:\n  - {between: [1, 2], k_x: 2e0, k_y: 1.5e1}\n  - [2, 3]\n")
    t = load_topology_file(f, G, 3)
    ref = topology_from_dict({"robots": 3, "edges": [{"between": [1, 2], "k_x": 2.0, "k_y": 15.0}, [2, 3]]}, G, 3)
    assert (t.links, t.gains) == (ref.links, ref.gains) and t.gains[0] == (2.0, 15.0)


def test_a_topology_file_that_is_not_a_mapping(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("just some words " * 300)
    with pytest.raises(ConfigError) as exc:
        load_topology_file(f, G, 4)
    text = str(exc.value)
    assert text.startswith(f"{f}: <top level>: invalid value 'just some words") and "(4799 characters)" in text
    assert "must be a YAML mapping, e.g. {robots: 4, edges: [[1, 2]]}" in text and len(text) < 300
