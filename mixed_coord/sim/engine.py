"""The reference engine: a readable loop over samples and robots.

It is the test oracle of every faster engine and of the ROS graph: each robot
is a :class:`~mixed_coord.core.agent.RobotAgent` (the code the robot nodes
run), neighbour errors travel through the core :class:`DelayLine` into each
robot's :class:`Inbox`, exactly as through the relay node.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.agent import RobotAgent
from ..core.delay import DelayLine, Inbox
from ..core.errors import SimulationDiverged
from ..core.memory import check_reference_run
from ..core.scenario import Scenario
from .result import Result


def check_error(sc: Scenario, i: int, k: int, q, e) -> None:
    """Raise :class:`SimulationDiverged` if robot i's pose or error at step k is unusable."""
    ex, ey = float(e[0]), float(e[1])
    d2 = ex * ex + ey * ey
    lim = sc.max_error_m
    # fast exact pass: finite values well inside the limit (NaN fails every comparison)
    if d2 < 0.999999 * lim * lim and math.isfinite(float(q[0]) + float(q[1]) + float(q[2]) + float(e[2])):
        return
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(e))):
        raise SimulationDiverged(i + 1, k * sc.ts_s, k, "its state is not finite")
    dist = float(np.hypot(e[0], e[1]))
    if dist > sc.max_error_m:
        raise SimulationDiverged(
            i + 1, k * sc.ts_s, k, f"its position error {dist:.4g} m exceeds safety.max_error_m = {sc.max_error_m} m"
        )


def simulate(sc: Scenario) -> Result:
    """Run a scenario in-process with the reference engine.

    A run that diverges stops at the offending sample and returns what was
    computed, with ``meta['status'] = 'diverged'`` and the message naming the
    robot and the time.

    Returns
    -------
    Result

    Raises
    ------
    ConfigError
        If the run would need more memory than is available (:mod:`mixed_coord.core.memory`).
    """
    check_reference_run(sc)
    m, N = sc.m, sc.steps
    agents = [RobotAgent(sc, i) for i in range(m)]
    links = sc.topology.links
    line = DelayLine(
        links, sc.link_delay_steps, arrivals=sc.channels.realisation.arrival if sc.channels.random else None
    )
    inboxes = [Inbox(a.neighbours) for a in agents]
    T = N + 1
    q = np.full((T, m, 3), np.nan)
    e = np.full((T, m, 3), np.nan)
    inputs = np.zeros((N, m, max([3] + [mo.input_size for mo in sc.models])))
    twists = np.zeros((N, m, 3))
    coupling = np.zeros((N, m, 2))
    received = np.full((N, len(links), 2), np.nan)
    status, message, last = "completed", "", N
    link_of = [{j: sc.topology.link_index(i, j) for j in a.neighbours} for i, a in enumerate(agents)]
    robots = list(enumerate(agents))
    try:
        for k in range(T):
            errs = [a.measure(k) for a in agents]
            q[k] = [a.q for a in agents]
            e[k] = errs
            for i, a in robots:
                check_error(sc, i, k, a.q, errs[i])
            if k == N:
                break
            for i, a in robots:
                line.send(i, k, a.shared(errs[i]))
            for link, ks, val in line.pop_arrivals(k):
                r, s = links[link]
                inboxes[r].offer(s, ks, val)
            cmds = []
            rk = received[k]
            for i, a in robots:
                held = a.held_values(k, inboxes[i])
                li = link_of[i]
                for j, val in held.items():
                    rk[li[j]] = val
                cmd = a.command(k, errs[i], held)
                cmds.append(cmd)
                inputs[k, i, : len(cmd.inp)] = cmd.inp
            twists[k] = [c.twist for c in cmds]
            coupling[k] = [c.coupling for c in cmds]
            for a, cmd in zip(agents, cmds):
                a.advance(cmd)
    except SimulationDiverged as exc:
        status, message, last = "diverged", str(exc), exc.step
    Tk = last + 1
    nk = min(last, N)
    return Result(
        t=sc.times[:Tk].copy(),
        q=q[:Tk],
        q_ref=sc.reference.q_ref[:Tk].copy(),
        e=e[:Tk],
        inputs=inputs[:nk],
        twists=twists[:nk],
        coupling=coupling[:nk],
        received=received[:nk],
        links=np.array(links, dtype=np.int64).reshape(-1, 2),
        meta={
            "scenario": sc.data,
            "types": list(sc.types),
            "status": status,
            "message": message,
            "engine": "reference",
        },
    )
