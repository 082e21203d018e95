"""The per-sample phases of the batched engine, in the order of :mod:`mixed_coord.core.step`.

Each phase reads and writes a :class:`~mixed_coord.sim.state.State`:

* :func:`measure`: the errors of sample k (core ``step.measure``, in place);
* :func:`~mixed_coord.sim.links.deliver` and :func:`~mixed_coord.sim.links.couple`:
  shared values, held values after the stale policy, coupling terms;
* :func:`perturbations`: drive-aways and pushes active at k;
* :func:`control`: per model group, the model's law and limits (core
  ``step.command_into``: ``step.command`` written into the group's rows, or
  ``step.fixed_command`` for a drive-away) on the group's stacked model, then
  its twist (``model.twist_into``);
* :func:`advance`: the exact ZOH step (core ``step.advance``, in place), plus a push.

The metrics and the divergence test run per chunk of samples (:mod:`mixed_coord.sim.chunks`).
"""

from __future__ import annotations

import numpy as np

from ..core import step
from .inplace import measure_into, zoh_into


def measure(st, j: int) -> None:
    """Errors of the chunk's sample j into ``st.error``; the pose is kept for the chunk, with whether every e_θ is
    a number (the wrap's shortcut says so, else a test), and the errors too for histories (the chunk's divergence
    test measures them again where it needs them)."""
    shortcut = measure_into(st.error, st.ref_pose[j], st.pose, st.slots.n_body, st.error_bufs)
    st.eth_numeric[j] = shortcut or not np.isnan(st.error[2]).any()
    np.copyto(st.pose_rows[j], st.pose)
    if st.histories:
        st.error_hist[j] = st.error


class Perturbation:
    """What the perturbations active at one sample do, per slot.

    Attributes
    ----------
    fixed : ndarray of bool (NS,) or None
        Slots whose input is a drive-away's fixed twist.
    fixed_twist : ndarray (3, NS) or None
        That twist (u, s, r).
    push : ndarray (2, NS) or None
        World velocity added by pushes.
    """

    __slots__ = ("fixed", "fixed_twist", "push")

    def __init__(self, fixed=None, fixed_twist=None, push=None):
        self.fixed, self.fixed_twist, self.push = fixed, fixed_twist, push


NONE = Perturbation()


def perturbations(st, k: int) -> Perturbation:
    """The perturbations active at sample k (a drive-away also zeroes the coupling term, as the core's agent)."""
    if not st.perturbed_steps[k]:
        return NONE
    plan, S = st.plan, st.slots
    B, m = plan.B, plan.m
    act = (plan.p_start <= k) & (k < plan.p_stop)
    fixed = np.zeros((B, m), dtype=bool)
    twist = np.zeros((B, m, 3))
    push = np.zeros((B, m, 2))
    members = np.arange(B)
    for n in range(plan.n_perturb):
        a = act[:, n]
        if not a.any():
            continue
        d = a & plan.p_drive[:, n]
        fixed[members[d], plan.p_robot[d, n]] = True
        twist[members[d], plan.p_robot[d, n]] = plan.p_twist[d, n]
        p = a & ~plan.p_drive[:, n]
        push[members[p], plan.p_robot[p, n]] += plan.p_push[p, n]
    out = Perturbation()
    if fixed.any():
        out.fixed = fixed.ravel()[S.bm]
        out.fixed_twist = twist.reshape(-1, 3)[S.bm].T
        st.coupling[:, out.fixed] = 0.0
    if push.any():
        out.push = push.reshape(-1, 2)[S.bm].T
    return out


def control(st, j: int, pert: Perturbation) -> None:
    """Per model group: input = the model's law with the coupling term, then its limits (or a drive-away's
    fixed twist through the model's inverse), kept as the group's previous input; its body twist into
    ``st.twist``."""
    fixed = pert.fixed
    for gs in st.groups:
        if gs.group.per_slot:
            _control_per_slot(st, gs, st.ref[j], pert)
            continue
        sl, g, model = gs.sl, gs.group, gs.model
        gs.turn ^= 1  # this sample's rows (the previous input stays in the other set)
        out, ref = gs.out[gs.turn], gs.refs_of(j)
        inp = step.command_into(model, out, gs.work, gs.e, ref, g.gains, gs.c, gs.th, g.wheel, gs.prev, gs.h, g.limited)
        if fixed is not None:
            fx = fixed[sl]
            if fx.any():
                tw = pert.fixed_twist[:, sl]
                inp_f = step.fixed_command(model, (tw[0], tw[1], tw[2]), gs.prev, gs.h, g.limited)
                inp = tuple(np.where(fx, a, b) for a, b in zip(inp_f, inp))
        gs.prev = inp
        model.twist_into(gs.U, inp, gs.work)
        if st.inputs is not None:
            for a, v in enumerate(inp):
                st.inputs[a, sl] = v


def _control_per_slot(st, gs, ref, pert: Perturbation) -> None:
    """:func:`control` of a small group, one slot at a time on Python floats with the slot's own model (the same
    core calls as the core's agent)."""
    g, sl = gs.group, gs.sl
    ex, ey, et = (a.tolist() for a in gs.e)
    cx, cy = (a.tolist() for a in gs.c)
    th = gs.th.tolist()
    refs = ref[3:8, sl].T.tolist()
    fixed = pert.fixed[sl].tolist() if pert.fixed is not None else None
    fixed_tw = pert.fixed_twist[:, sl].T.tolist() if fixed is not None else None
    prev, hs, limited = gs.prev, gs.h_slots, g.limited
    inputs, twists = [], []
    for s, model in enumerate(g.models):
        if fixed is not None and fixed[s]:
            inp = step.fixed_command(model, tuple(fixed_tw[s]), prev[s], hs[s], limited)
        else:
            inp = step.command(
                model,
                (ex[s], ey[s], et[s]),
                refs[s],
                g.gain_rows[s],
                (cx[s], cy[s]),
                th[s],
                g.wheel_rows[s],
                prev[s],
                hs[s],
                limited,
            )
        inputs.append(inp)
        twists.append(model.twist_of(inp))
    gs.prev = inputs
    st.twist[:, sl] = np.array(twists, dtype=float).T
    if st.inputs is not None:
        st.inputs[: g.input_size, sl] = np.array(inputs, dtype=float).T


def advance(st, pert: Perturbation) -> None:
    """The pose at t_{k+1}: the exact ZOH step of the twist over h, plus a push's velocity times h."""
    zoh_into(st.pose, st.twist, st.h, st.h2, st.zoh_bufs)
    if pert.push is not None:
        np.add(st.pose[0:2], pert.push * st.h, out=st.pose[0:2])
