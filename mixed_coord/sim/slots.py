"""The batched engine's layout: every (member b, robot i) is a slot of flat arrays, grouped by model class.

Slots are sorted by (group, robot, member), a group being one robot-model
class: every group is a contiguous slice, so a model's law, limits and twist
run once per step on the group's slots through one *stacked* model object
(:meth:`~mixed_coord.core.models.base.RobotModel.stacked`: the same methods, its
parameters arrays over the group's slots). Groups of non-holonomic models come
first (in order of first appearance), then the holonomic ones, so the
body-frame slots are one slice too. Where every member has the same types, a
robot's slots across the batch are one block of B (slot = pos · B + b), so
neighbour values are gathered block by block.
"""

from __future__ import annotations

import numpy as np

#: groups of at most this many slots run their law one slot at a time on Python floats (as the core's agent does):
#: on a few slots a ufunc call costs more than the arithmetic of a whole robot
PER_SLOT_MAX = 4


def uniform(a):
    """A float where every entry is equal (cheaper in the hot loop), else the float array."""
    a = np.asarray(a, dtype=float)
    return float(a.flat[0]) if a.size and np.all(a == a.flat[0]) else a


def uniform_bool(a):
    """A bool where every entry is equal (the core's choices are then Python choices), else the bool array."""
    a = np.asarray(a, dtype=bool)
    return bool(a.flat[0]) if a.size and np.all(a == a.flat[0]) else a


class ModelGroup:
    """The slots of one model class and what its law reads per slot.

    Attributes
    ----------
    cls : type
        The model class.
    sl : slice
        Its slots.
    n : int
        Number of slots.
    model : RobotModel
        ``cls.stacked`` of the slots' models.
    body : bool
        Errors in the body frame (``not cls.holonomic``).
    gains : tuple of 3 floats or arrays (n,)
        Law gains (k_x, k_y, k_θ) per slot.
    wheel : bool or ndarray of bool (n,)
        The wheel injection selected (``coupling.omni_injection: wheel``).
    limited : bool
        Some slot has a finite limit (``model.has_limits``): the limits run on every slot of the
        group (an infinite limit leaves a value unchanged, bit for bit).
    input_size : int
    """

    def __init__(self, cls, sl: slice, models, gains, wheel):
        self.cls, self.sl = cls, sl
        self.n = sl.stop - sl.start
        self.model = cls.stacked(models)
        self.body = not cls.holonomic
        self.gains = tuple(uniform(gains[:, a]) for a in range(3))
        self.wheel = uniform_bool(wheel)
        self.limited = bool(self.model.has_limits)
        self.input_size = len(cls.input_names)
        # one robot at a time (small groups): each slot's own model, gains and choice, as floats
        self.per_slot = self.n <= PER_SLOT_MAX
        if self.per_slot:
            self.models = list(models)
            self.gain_rows = [tuple(float(x) for x in row) for row in np.asarray(gains, float).reshape(-1, 3)]
            self.wheel_rows = [bool(w) for w in np.broadcast_to(np.asarray(wheel, bool), (self.n,))]

    def initial_input(self):
        """The input held before sample 0: one array per component, or (per-slot groups) one tuple of floats
        per slot."""
        if self.per_slot:
            return [tuple(float(v) for v in mo.initial_input()) for mo in self.models]
        return tuple(np.full(self.n, float(v)) for v in self.model.initial_input())


class Slots:
    """Slot order of a :class:`~mixed_coord.sim.plan.Plan`.

    Attributes
    ----------
    bm : ndarray of int, (n,)
        Flat index b · m + i of every slot.
    b, i : ndarray of int, (n,)
        Member and robot of every slot.
    sidx : ndarray of int, (B, m)
        Slot of (b, i).
    n : int
        B · m.
    groups : list of ModelGroup
        In slot order.
    n_body : int
        The body-frame slots are ``slice(0, n_body)``.
    robot_major, pos_robot, pos
        Whether slot = pos · B + b (every member has the same types), the robot at each position
        and the position of each robot.
    """

    def __init__(self, plan):
        B, m = plan.B, plan.m
        self.B, self.m, self.n = B, m, B * m
        classes: list = []
        group_of = np.zeros((B, m), dtype=np.int64)
        for b in range(B):
            for i, mo in enumerate(plan.scs[b].models):
                c = type(mo)
                if c not in classes:
                    classes.append(c)
                group_of[b, i] = classes.index(c)
        order = sorted(range(len(classes)), key=lambda g: (classes[g].holonomic, g))
        rank = np.empty(len(classes), dtype=np.int64)
        rank[order] = np.arange(len(classes))
        flat_g = rank[group_of].ravel()
        bm = np.arange(B * m)
        self.bm = np.lexsort((bm // m, bm % m, flat_g))
        self.b, self.i = self.bm // m, self.bm % m
        sidx = np.empty(B * m, dtype=np.int64)
        sidx[self.bm] = np.arange(B * m)
        self.sidx = sidx.reshape(B, m)
        counts = np.bincount(flat_g, minlength=len(classes))
        self.groups = []
        start = 0
        for g in range(len(classes)):
            sl = slice(start, start + int(counts[g]))
            sb, si = self.b[sl], self.i[sl]
            models = [plan.scs[b].models[i] for b, i in zip(sb.tolist(), si.tolist())]
            self.groups.append(ModelGroup(classes[order[g]], sl, models, plan.gains[sb, si], plan.wheel[sb]))
            start = sl.stop
        self.n_body = sum(g.n for g in self.groups if g.body)
        self.pos_robot = self.i[::B] if B else self.i
        self.robot_major = (
            bool(B)
            and np.array_equal(self.b, np.tile(np.arange(B), m))
            and np.array_equal(self.i, np.repeat(self.pos_robot, B))
        )
        self.pos = np.argsort(self.pos_robot) if self.robot_major else None  # robot -> pos

    def of(self, a):
        """A (B, m)-broadcastable array as one value per slot, (n,)."""
        return np.broadcast_to(np.asarray(a), (self.B, self.m)).ravel()[self.bm]

    def of_member(self, a):
        """A (B,) array of members as one value per slot, (n,)."""
        return np.asarray(a)[self.b]
