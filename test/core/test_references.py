import math

import numpy as np
import pytest

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.fleet_reference import fleet_reference
from mixed_coord.core.formations import FORMATIONS, TRIANGLE_OFFSETS_M, formation_from_config
from mixed_coord.core.references import PATHS, Circle, FigureEight, Line, Lissajous, Spline

PATH_CASES = [
    FigureEight(a_m=2.0, b_m=1.0, period_s=60.0),
    FigureEight(a_m=1.3, b_m=0.7, period_s=17.0, center_m=(0.4, -2.0)),
    Circle(radius_m=0.8, period_s=-23.0, center_m=(1.0, 2.0), phase_rad=0.3),
    Line(start_m=(1.0, -1.0), velocity_mps=(0.3, -0.2)),
    Lissajous(a_m=1.5, b_m=0.9, n_x=3, n_y=2, period_s=50.0),
    Spline(waypoints_m=((0, 0), (1.0, 0.5), (2.0, -0.3), (2.5, 1.0), (1.0, 2.0)), times_s=(0, 7, 15, 22, 31)),
    Spline(waypoints_m=((0, 0), (2.0, 0.5), (1.0, 2.0), (0, 0)), times_s=(0, 10, 20, 30), boundary="periodic"),
]


def _fd(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("path", PATH_CASES, ids=lambda p: type(p).__name__)
def test_analytic_derivatives_match_finite_differences(path):
    # Avoid spline knots, where the jerk (and, for finite differences, the second derivative) jumps.
    t = np.array([0.37, 3.3, 12.1, 18.9, 26.2, 44.4])
    h = 1e-5
    s = path.sample(t)
    assert np.allclose(s.v, _fd(lambda x: path.sample(x).p, t, h), atol=1e-7)
    assert np.allclose(s.a, _fd(lambda x: path.sample(x).v, t, h), atol=1e-7)
    assert np.allclose(s.j, _fd(lambda x: path.sample(x).a, t, h), atol=1e-6)


def test_figure_eight_is_the_spec_curve():
    p = FigureEight()
    t = np.array([0.0, 15.0, 7.5])
    s = p.sample(t)
    assert np.allclose(s.p, [[0, 0], [2.0, 0.0], [2 * math.sin(math.pi / 4), 1.0]], atol=1e-15)
    speed = np.hypot(*p.sample(np.linspace(0, 60, 60001)).v.T)
    assert 0.138 < speed.min() < 0.140 and 0.295 < speed.max() < 0.297


def test_spline_passes_through_waypoints_and_periodic_wraps():
    sp = PATH_CASES[5]
    assert np.allclose(sp.sample(np.array(sp.times_s, float)).p, sp.waypoints_m, atol=1e-12)
    per = PATH_CASES[6]
    a, b = per.sample(np.array([1.0, 31.0, 61.0])).p, per.sample(np.array([1.0])).p
    assert np.allclose(a, b, atol=1e-12)
    with pytest.raises(ConfigError, match="strictly increasing"):
        Spline(waypoints_m=((0, 0), (1, 1), (2, 0)), times_s=(0, 2, 1))


def test_registries_cover_every_kind():
    assert PATHS.names() == ["circle", "figure_eight", "line", "lissajous", "spline"]
    assert FORMATIONS.names() == ["circle", "grid", "line", "offsets", "platoon", "triangle", "wedge"]


def test_triangle_and_platoon_are_the_spec_formations():
    path = FigureEight()
    t = np.array([0.0, 5.0, 40.0])
    c = path.sample(t)
    tri = formation_from_config({"kind": "triangle"}, 4).sample(path, t)
    assert np.allclose(tri.p - c.p[:, None, :], np.array(TRIANGLE_OFFSETS_M)[None], atol=1e-15)
    # Equilateral with side 0.5 * sqrt(3) and robot 4 at the centre.
    d = np.array(TRIANGLE_OFFSETS_M)
    sides = [np.linalg.norm(d[a] - d[b]) for a, b in ((0, 1), (1, 2), (0, 2))]
    assert np.allclose(sides, 0.5 * math.sqrt(3)) and np.allclose(np.linalg.norm(d[:3], axis=1), 0.5)
    pl = formation_from_config({"kind": "platoon", "lag_s": 2.0}, 4).sample(path, t)
    for i in range(4):
        assert np.allclose(pl.p[:, i], path.sample(t - 2.0 * i).p, atol=1e-15)


@pytest.mark.parametrize("kind", ["line", "wedge", "circle", "grid"])
@pytest.mark.parametrize("m", [1, 3, 7, 16])
def test_generated_formations_have_m_distinct_slots(kind, m):
    f = formation_from_config({"kind": kind}, m)
    d = np.array(f.offsets_m)
    assert d.shape == (m, 2)
    gaps = [np.linalg.norm(d[a] - d[b]) for a in range(m) for b in range(a + 1, m)]
    assert not gaps or min(gaps) > 0.1


def test_path_frame_offsets_turn_with_the_path_and_have_exact_derivatives():
    path = Circle(radius_m=2.0, period_s=40.0)
    f = formation_from_config({"kind": "offsets", "frame": "path", "offsets_m": [[0.0, 0.5], [-0.5, 0.0]]}, 2)
    t = np.linspace(1.0, 30.0, 7)
    s = f.sample(path, t)
    # On a counter-clockwise circle, an offset 0.5 m to the left of the path points at the centre.
    assert np.allclose(np.linalg.norm(s.p[:, 0], axis=1), 1.5, atol=1e-12)
    h = 1e-5
    assert np.allclose(s.v, (f.sample(path, t + h).p - f.sample(path, t - h).p) / (2 * h), atol=1e-7)
    assert np.allclose(s.a, (f.sample(path, t + h).v - f.sample(path, t - h).v) / (2 * h), atol=1e-7)
    fig = formation_from_config({"kind": "wedge", "frame": "path"}, 5)
    s8 = fig.sample(FigureEight(), t)
    assert np.allclose(
        s8.a, (fig.sample(FigureEight(), t + h).v - fig.sample(FigureEight(), t - h).v) / (2 * h), atol=1e-7
    )


def test_unicycle_reference_quantities():
    path = Circle(radius_m=0.5, period_s=10.0)
    f = formation_from_config({"kind": "offsets", "offsets_m": [[0, 0], [0, 0]]}, 2)
    t = np.linspace(0, 10, 11)
    ref = fleet_reference(path, f, [True, False], t)
    w = 2 * math.pi / 10
    assert np.allclose(ref.v_ref, 0.5 * w)
    assert np.allclose(ref.omega_ref[:, 0], w) and np.all(ref.omega_ref[:, 1] == 0)
    assert np.allclose(np.cos(ref.q_ref[:, 0, 2]), -np.sin(w * t), atol=1e-12)
    assert np.all(ref.q_ref[:, 1, 2] == 0.0) and np.all(ref.qdot_ref[:, 1, 2] == 0.0)
    ref_path = fleet_reference(path, f, [True, False], t, omni_heading="path")
    assert np.allclose(ref_path.q_ref[:, 1, 2], ref_path.q_ref[:, 0, 2])


def test_zero_speed_unicycle_reference_is_refused_naming_robot_and_time():
    path = Line(velocity_mps=(0.0, 0.0))
    f = formation_from_config({"kind": "line"}, 3)
    with pytest.raises(ConfigError, match=r"robot 1's reference speed is 0 m/s at t = 0.0000 s"):
        fleet_reference(path, f, [True, False, True], np.arange(5) * 0.1)
    # Omni robots may stand still.
    fleet_reference(path, f, [False, False, False], np.arange(5) * 0.1)
