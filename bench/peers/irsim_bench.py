"""Peer benchmark: the paper scenario's unicycle tracking loop, run by IR-SIM.

Standalone on purpose: it imports only ``irsim``, ``numpy`` and the standard
library (not ``mixed_coord``), so it runs in the virtual environment that
``run_irsim.sh`` makes for it.

What it runs (see docs/paper-study.md): 4 differential-drive (unicycle)
robots, no obstacles, no sensors, no figure, tracking the 'triangle' formation
around a lemniscate of Gerono c(t) = (2 sin Ωt, sin 2Ωt), Ω = 2π/60, at
Ts = 0.01 s, with the unicycle law

    v = v_r cos e_θ + k_x e_x,
    ω = ω_r + k_y v_r e_y sinc(e_θ) + k_θ e_θ,   k_x = 0.4, k_y = 100, k_θ = 0.5,

and no coupling term. Each step reads every robot's (x, y, θ) from IR-SIM,
computes the 4 (v, ω) commands and hands them to ``env.step``. Only that loop
is timed; building the environment is reported apart (``setup_s``). The loop
is repeated ``--reps`` times from the same initial state (``env.reset()``
between repetitions, untimed).

IR-SIM integrates the unicycle with one explicit Euler step per sample
(``irsim/lib/algorithm/kinematics.py: differential_kinematics``), where the
project integrates the zero-order-hold input exactly; the script also runs the
same law with the exact integrator (untimed, plain Python) so the two tracking
errors can be compared.

Prints ONE JSON object on one line to stdout (IR-SIM's own log lines are sent
to stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import sys
import tempfile
import time

import numpy as np

# ``import irsim`` tries the TkAgg and Qt5Agg matplotlib backends in turn and
# print()s each failure to stdout (irsim/env/env_base.py,
# _set_matplotlib_backend): import it with stdout sent to stderr.
with contextlib.redirect_stdout(sys.stderr):
    import irsim

TS = 0.01
OMEGA = 2.0 * math.pi / 60.0
A, B = 2.0, 1.0
KX, KY, KTH = 0.4, 100.0, 0.5
S3 = 0.25 * math.sqrt(3.0)
OFFSETS = [(0.5, 0.0), (-0.25, S3), (-0.25, -S3), (0.0, 0.0)]  # 'triangle' d_i
INIT_OFFSETS = [(0.1, -0.1), (-0.1, 0.1), (0.1, 0.1), (-0.1, -0.1)]  # o_i
VEL_MAX = [5.0, 10.0]  # [v m/s, ω rad/s]: wide enough never to clip this loop
VEL_MIN = [-5.0, -10.0]
ROBOT_RADIUS = 0.05  # geometry only matters for IR-SIM's collision query


def centre(t: float):
    """c(t), ċ(t), c̈(t) of the lemniscate of Gerono."""
    s1, c1 = math.sin(OMEGA * t), math.cos(OMEGA * t)
    s2, c2 = math.sin(2 * OMEGA * t), math.cos(2 * OMEGA * t)
    return ((A * s1, B * s2), (A * OMEGA * c1, 2 * B * OMEGA * c2), (-A * OMEGA**2 * s1, -4 * B * OMEGA**2 * s2))


def reference(t: float):
    """Shared feed-forward (θ_r, v_r, ω_r) and the centre position c(t).

    The 'triangle' offsets are world-fixed, so every robot's reference has the
    same derivatives as the centre."""
    (cx, cy), (dx, dy), (ddx, ddy) = centre(t)
    vr2 = dx * dx + dy * dy
    return cx, cy, math.atan2(dy, dx), math.sqrt(vr2), (dx * ddy - dy * ddx) / vr2


def wrap(a: float) -> float:
    """Angle into (−π, π]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def control(x: float, y: float, th: float, xr: float, yr: float, thr: float, vr: float, wr: float):
    """The unicycle tracking law of docs/paper-study.md, no coupling term."""
    ex_w, ey_w = xr - x, yr - y
    c, s = math.cos(th), math.sin(th)
    ex = c * ex_w + s * ey_w
    ey = -s * ex_w + c * ey_w
    eth = wrap(thr - th)
    sinc = math.sin(eth) / eth if eth != 0.0 else 1.0
    v = vr * math.cos(eth) + KX * ex
    w = wr + KY * vr * ey * sinc + KTH * eth
    return v, w


def initial_states():
    cx, cy, thr, _, _ = reference(0.0)
    return [[cx + d[0] + o[0], cy + d[1] + o[1], thr] for d, o in zip(OFFSETS, INIT_OFFSETS, strict=True)]


def world_config() -> dict:
    """The IR-SIM world as a YAML document (written as JSON, which YAML reads)."""
    return {
        "world": {
            "height": 10,
            "width": 10,
            "offset": [-5, -5],
            "step_time": TS,
            "sample_time": TS,
            "collision_mode": "unobstructed",  # the paper study has no collisions
            "control_mode": "auto",
        },
        "robot": [
            {
                "kinematics": {"name": "diff"},
                "shape": {"name": "circle", "radius": ROBOT_RADIUS},
                "state": st,
                "vel_max": VEL_MAX,
                "vel_min": VEL_MIN,
                # no "acce": the diff model's default is [inf, inf] (checked in main)
            }
            for st in initial_states()
        ],
    }


def make_env():
    """Build a headless IR-SIM environment from a temporary world file."""
    fd, path = tempfile.mkstemp(prefix="irsim_peer_", suffix=".yaml")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(world_config(), f)
        # IR-SIM's loguru console sink is bound to sys.stdout as it is when the
        # environment is built: build it while stdout points at stderr, so the
        # JSON result stays the only thing on stdout.
        with contextlib.redirect_stdout(sys.stderr):
            env = irsim.make(path, display=False, headless=True, log_level="WARNING", log_file=None)
    finally:
        os.unlink(path)
    return env


def run_loop(env, robots, steps: int, record: bool = False):
    """The timed closed loop: read states, compute the law, step IR-SIM."""
    max_v = max_w = 0.0
    errs = [] if record else None
    track = [] if record else None
    step = env.step
    for k in range(steps):
        cx, cy, thr, vr, wr = reference(k * TS)
        actions = []
        for r, d in zip(robots, OFFSETS, strict=True):
            st = r.state
            v, w = control(st[0, 0], st[1, 0], st[2, 0], cx + d[0], cy + d[1], thr, vr, wr)
            actions.append([v, w])
            if record:
                max_v, max_w = max(max_v, abs(v)), max(max_w, abs(w))
        if record:
            errs.append(
                max(
                    math.hypot(cx + d[0] - r.state[0, 0], cy + d[1] - r.state[1, 0])
                    for r, d in zip(robots, OFFSETS, strict=True)
                )
            )
            track.append([(r.state[0, 0], r.state[1, 0]) for r in robots])
        step(actions)
    if record:
        track.append([(r.state[0, 0], r.state[1, 0]) for r in robots])
    return max_v, max_w, errs, track


def position_errors(robots, t: float):
    cx, cy, _, _, _ = reference(t)
    return [
        math.hypot(cx + d[0] - r.state[0, 0], cy + d[1] - r.state[1, 0]) for r, d in zip(robots, OFFSETS, strict=True)
    ]


def exact_zoh_errors(steps: int):
    """Same law and initial state, the input held over each sample and integrated
    exactly (the project's integrator); returns the per-step max position error
    and the positions. Untimed; for comparison only."""
    q = [list(s) for s in initial_states()]
    errs, track = [], []
    for k in range(steps + 1):
        cx, cy, thr, vr, wr = reference(k * TS)
        errs.append(max(math.hypot(cx + d[0] - s[0], cy + d[1] - s[1]) for s, d in zip(q, OFFSETS, strict=True)))
        track.append([(s[0], s[1]) for s in q])
        if k == steps:
            break
        for s, d in zip(q, OFFSETS, strict=True):
            v, w = control(s[0], s[1], s[2], cx + d[0], cy + d[1], thr, vr, wr)
            h = TS
            z = w * h / 2.0
            sinc = math.sin(z) / z if z != 0.0 else 1.0
            mid = s[2] + z
            s[0] += h * sinc * v * math.cos(mid)
            s[1] += h * sinc * v * math.sin(mid)
            s[2] = wrap(s[2] + w * h)
    return errs, track


def irsim_version() -> str:
    v = getattr(irsim, "__version__", None)
    if v:
        return str(v)
    from importlib.metadata import version

    return version("ir-sim")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000, help="closed-loop steps per repetition (default 6000)")
    ap.add_argument("--reps", type=int, default=5, help="timed repetitions (default 5)")
    ap.add_argument("--json", metavar="FILE", help="also write the JSON result to FILE")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.reps < 1:
        ap.error("--steps and --reps must be positive")

    t0 = time.perf_counter()
    env = make_env()
    robots = list(env.robot_list)
    setup_s = time.perf_counter() - t0
    assert len(robots) == 4, robots
    assert abs(env.step_time - TS) < 1e-12, env.step_time
    for r in robots:  # limits as configured: wide speed limits, no acceleration limit
        assert np.isinf(r.info.acce).all(), r.info.acce
        assert r.vel_max.ravel().tolist() == VEL_MAX and r.vel_min.ravel().tolist() == VEL_MIN

    seconds = []
    with contextlib.redirect_stdout(sys.stderr):
        for _ in range(args.reps):
            env.reset()
            t0 = time.perf_counter()
            run_loop(env, robots, args.steps)
            seconds.append(time.perf_counter() - t0)
        final = position_errors(robots, args.steps * TS)
        sim_time = float(env.time)
        # one more, untimed pass that records the error along the way and the
        # largest commands, to show the loop tracks and the limits never clip
        env.reset()
        max_v, max_w, errs, track = run_loop(env, robots, args.steps, record=True)
        errs.append(max(position_errors(robots, args.steps * TS)))
        env.end(0)

    exact, exact_track = exact_zoh_errors(args.steps)
    deviation = max(
        math.hypot(a[0] - b[0], a[1] - b[1])
        for ra, rb in zip(track, exact_track, strict=True)
        for a, b in zip(ra, rb, strict=True)
    )
    after = int(round(5.0 / TS))  # "after the start": from t = 5 s on
    med = statistics.median(seconds)
    out = {
        "tool": "ir-sim",
        "version": irsim_version(),
        "robots": 4,
        "steps": args.steps,
        "ts_s": TS,
        "setup_s": setup_s,
        "seconds": seconds,
        "median_s": med,
        "robot_steps_per_s": 4 * args.steps / med,
        "final_max_position_error_m": max(final),
        "max_position_error_after_5s_m": max(errs[after:]) if len(errs) > after else None,
        "exact_zoh_final_max_position_error_m": exact[-1],
        "exact_zoh_max_position_error_after_5s_m": max(exact[after:]) if len(exact) > after else None,
        "max_deviation_from_exact_zoh_m": deviation,
        "integrator": "explicit Euler (irsim differential_kinematics)",
        "sim_time_s": sim_time,
        "max_abs_v_cmd": max_v,
        "max_abs_omega_cmd": max_w,
        "vel_max": VEL_MAX,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
    }
    line = json.dumps(out)
    if args.json:
        with open(args.json, "w") as f:
            f.write(line + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
