"""The one-way data flow: the core imports no ROS, plotting or command-line code; registries are filled."""

import subprocess
import sys

from mixed_coord.core.formations import FORMATIONS
from mixed_coord.core.laws import COUPLINGS
from mixed_coord.core.models import MODELS
from mixed_coord.core.references import PATHS
from mixed_coord.core.topology import TOPOLOGIES

CORE = ["agent", "channels", "delay", "errors", "fleet_reference", "formations", "geometry", "io", "laws", "memory",
        "metrics", "models", "references", "registry", "resources", "scenario", "schema", "topics", "topology"]


def test_core_and_engine_import_no_ros_plotting_or_cli():
    code = ("import sys\n" + "".join(f"import mixed_coord.core.{m}\n" for m in CORE)
            + "import mixed_coord.sim.engine, mixed_coord.sim.result\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'matplotlib', 'rosbags', 'mcap', 'argparse') or m in ('mixed_coord.cli',) "
            "or m.startswith(('mixed_coord.nodes', 'mixed_coord.commands')))\n"
            "print(','.join(bad))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ""


def test_core_modules_are_all_listed():
    import pathlib

    import mixed_coord.core as core

    files = sorted(f.stem for f in pathlib.Path(core.__file__).parent.glob("*.py") if f.stem != "__init__")
    assert files == CORE


def test_every_registry_is_filled():
    assert MODELS.names() == ["omni3", "unicycle"]
    assert PATHS.names() == ["circle", "figure_eight", "line", "lissajous", "spline"]
    assert "platoon" in FORMATIONS and "triangle" in FORMATIONS
    assert COUPLINGS.names() == ["consensus", "consensus-saturated", "paper"]
    assert TOPOLOGIES.names() == ["complete", "cross-pairs", "none", "pairs", "path", "ring", "star"]
