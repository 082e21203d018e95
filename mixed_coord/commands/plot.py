"""``mixed-coord plot RESULT|BAG [--out FILE]``: trajectories, errors and pair distances of one run."""

from __future__ import annotations

from pathlib import Path

from ..core.errors import ConfigError


def add_arguments(p) -> None:
    p.add_argument("run", type=Path, help="a result.npz (mixed-coord run --out) or a bag folder / .mcap")
    p.add_argument("--out", type=Path, help="image file (.png, .svg, .pdf); default: next to the input")


def load_run(path: Path):
    """A Result from a result .npz or a recorded bag."""
    from ..sim.result import Result

    path = Path(path)
    if not path.exists():
        raise ConfigError("run", str(path), "no such file or folder: give a result.npz or a bag")
    if path.is_file() and path.suffix == ".npz":
        return Result.load(path)
    from ..bag.convert import bag_to_result

    return bag_to_result(path)


def run(args) -> int:
    from ..plotting import plot_result

    result = load_run(args.run)
    out = args.out or (args.run.parent if args.run.is_file() else args.run) / "plot.png"
    paths = plot_result(result, out)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
