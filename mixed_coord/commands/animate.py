"""``mixed-coord animate RESULT|BAG --out run.gif|run.mp4``: animate the fleet."""

from __future__ import annotations

import sys
from pathlib import Path

from ..core.errors import ConfigError
from .plot import load_run


def add_arguments(p) -> None:
    p.add_argument("run", type=Path, help="a result.npz or a bag folder / .mcap")
    p.add_argument("--out", type=Path, required=True, help="run.gif, or run.mp4 (needs the 'video' extra)")
    p.add_argument("--fps", type=int, default=20, help="frames per second (default 20)")
    p.add_argument("--speed", type=float, default=4.0, help="simulated seconds per video second (default 4)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from ..plotting import animate

    if args.out.suffix.lower() not in (".gif", ".mp4"):
        raise ConfigError("--out", str(args.out), "must end in .gif or .mp4", "--out")
    if args.fps < 1 or not args.speed > 0:
        raise ConfigError("--fps/--speed", [args.fps, args.speed], "fps must be >= 1 and speed > 0")
    if args.out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError(
                "--out",
                str(args.out),
                "MP4 needs the optional 'video' extra (pip install 'mixed_coord[video]'); write a .gif instead",
                "--out",
            ) from None
    result = load_run(args.run)

    def progress(done, total):
        if args.quiet:
            return
        w = 30
        sys.stderr.write(
            f"\ranimate [{'#' * (w * done // total)}{'-' * (w - w * done // total)}] {done}/{total} frames"
        )
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    animate(result, args.out, fps=args.fps, speed=args.speed, progress=progress)
    print(f"wrote {args.out}")
    return 0
