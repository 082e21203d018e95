"""In-place forms of core functions for the batched engine's hot loop, bit for bit the core's numbers.

Each function here performs the operations of one core function in the same
order (IEEE arithmetic is exact per operation, so the same operations give the
same bits) into preallocated buffers, so that a step allocates nothing where
the arrays are large. ``test/sim/test_inplace.py`` checks every one against its
core function, bit for bit. Where a form differs in an operation it says why
the result is still the same:

* sinc(z) = sin(z)/z with sinc(0) = 1 is ``fmin(sin(z)/z, 1)``: for finite
  z != 0, |sin z| <= |z| for the faithfully rounded libm sin because z is a
  double, so fmin leaves sin(z)/z alone, while 0/0 is NaN, which fmin turns
  into 1 (a non-finite z gives 1 instead of NaN, but then θ is already
  non-finite and so is the new pose);
* wrap(a) = π − ((π − a) mod 2π): for |π − a| < 2π numpy's float mod of t is
  exactly t or t + 2π, so the mod is replaced by a compare and an add there;
* r h / 2 is r · (h / 2) (scaling by 1/2 is exact).

The core functions that would make these forms unnecessary are listed in
``mixed_coord/sim/batched.py`` (an ``out=`` argument and precomputed cos θ, sin θ).
"""

from __future__ import annotations

import numpy as np

from ..core.geometry import wrap_angle

TWO_PI = 2.0 * np.pi
mul, add, sub, div, cos, sin, sqrt, fmin = (
    np.multiply,
    np.add,
    np.subtract,
    np.divide,
    np.cos,
    np.sin,
    np.sqrt,
    np.fmin,
)
maxr, minr = np.maximum.reduce, np.minimum.reduce


class ErrorBuffers:
    """Work arrays of :func:`measure_into` for n slots, the first ``n_body`` in the body frame, and the views it
    uses of them and of its E and Q, made once for each pair of arrays (a view costs as much as a small ufunc call)."""

    def __init__(self, n: int, n_body: int):
        self.cs = np.empty((2, n_body))  # cos θ, sin θ of the body-frame slots
        self.ta, self.tb = np.empty((2, n_body)), np.empty((2, n_body))
        self.wt1, self.wt2 = np.empty(n), np.empty(n)
        self.wb = np.empty(n, dtype=bool)
        self._of = self._views = None

    def views(self, E, Q, n_body: int):
        """(θ, e_x, e_y, e_θ, cos θ, sin θ, ta0, ta1, tb0, tb1) of the body-frame slots (e_θ of every slot)."""
        if self._of is None or self._of[0] is not E or self._of[1] is not Q:
            cs, ta, tb = self.cs, self.ta, self.tb
            nb = slice(0, n_body)
            self._views = (Q[2, nb], E[0, nb], E[1, nb], E[2], cs[0], cs[1], ta[0], ta[1], tb[0], tb[1])
            self._of = (E, Q)
        return self._views


def measure_into(E, ref_pose, Q, n_body: int, buf: ErrorBuffers) -> bool:
    """:func:`mixed_coord.core.step.measure` of every slot into E (3, n): :func:`~mixed_coord.core.laws.body_error`
    for the slots ``[:n_body]``, :func:`~mixed_coord.core.laws.world_error` for the others.

    Returns whether the wrap took its exact shortcut (False also when some θ is not finite).
    """
    th, ex, ey, eth, c, s, ta0, ta1, tb0, tb1 = buf.views(E, Q, n_body)
    sub(ref_pose, Q, out=E)  # dx = x_r − x, dy = y_r − y, θ_r − θ
    if n_body:
        cos(th, out=c)
        sin(th, out=s)
        cs, ta, tb = buf.cs, buf.ta, buf.tb
        mul(cs, ex, out=ta)  # c dx, s dx
        mul(cs, ey, out=tb)  # c dy, s dy
        add(ta0, tb1, out=ex)  # c dx + s dy
        sub(tb0, ta1, out=ey)  # −s dx + c dy (= c dy − s dx exactly)
    return wrap_into(eth, buf)


def wrap_into(a, buf: ErrorBuffers) -> bool:
    """a <- :func:`~mixed_coord.core.geometry.wrap_angle` (a), in place; True where the exact shortcut applied."""
    t, t2, neg = buf.wt1, buf.wt2, buf.wb
    sub(np.pi, a, out=t)
    hi, lo = maxr(t), minr(t)
    if hi < TWO_PI and lo > -TWO_PI:  # NaN fails both
        if lo < 0.0:
            np.less(t, 0.0, out=neg)
            mul(neg, TWO_PI, out=t2)
            add(t, t2, out=t)
        sub(np.pi, t, out=a)
        return True
    a[:] = wrap_angle(a)
    return False


class ZohBuffers:
    """Work arrays of :func:`zoh_into` for n slots, and the views it uses of them and of its Q and U, made once
    for each pair of arrays."""

    def __init__(self, n: int):
        self.half, self.scale, self.mid = np.empty(n), np.empty(n), np.empty(n)
        self.cs, self.p1, self.p2 = np.empty((2, n)), np.empty((2, n)), np.empty((2, n))
        self._of = self._views = None

    def views(self, Q, U):
        """(u, s, r, θ, (x, y), cos, sin, p1 rows, p2 rows)."""
        if self._of is None or self._of[0] is not Q or self._of[1] is not U:
            cs, p1, p2 = self.cs, self.p1, self.p2
            self._views = (U[0], U[1], U[2], Q[2], Q[0:2], cs[0], cs[1], p1[0], p1[1], p2[0], p2[1])
            self._of = (Q, U)
        return self._views


def zoh_into(Q, U, h, h2, buf: ZohBuffers) -> None:
    """Q <- :func:`~mixed_coord.core.geometry.zoh_components` (x, y, θ, u, s, r, h), in place.

    Q (3, n) rows (x, y, θ); U (3, n) rows (u, s, r); ``h2`` = h / 2.
    """
    u, s, r, th, xy, c, sn, p10, p11, p20, p21 = buf.views(Q, U)
    half, scale, mid, cs, p1, p2 = buf.half, buf.scale, buf.mid, buf.cs, buf.p1, buf.p2
    mul(r, h2, out=half)  # r h / 2
    sin(half, out=scale)
    div(scale, half, out=scale)
    fmin(scale, 1.0, out=scale)  # sinc(r h / 2)
    mul(h, scale, out=scale)  # h sinc(r h / 2)
    add(th, half, out=mid)
    cos(mid, out=c)
    sin(mid, out=sn)
    mul(cs, u, out=p1)  # c u, s u
    mul(cs, s, out=p2)  # c s, s s
    sub(p10, p21, out=p10)  # c u − s s
    add(p11, p20, out=p11)  # s u + c s
    mul(scale, p1, out=p1)
    add(xy, p1, out=xy)
    mul(r, h, out=half)
    add(th, half, out=th)


def paper_coupling_into(e, enb, k, out, tmp, small):
    """:func:`mixed_coord.core.laws.paper_coupling` (e, ê, k) into ``out``: k ê (e − ê) / sqrt(1 + e² + ê²)."""
    mul(k, enb, out=out)
    sub(e, enb, out=tmp)
    mul(out, tmp, out=out)
    mul(e, e, out=small)
    add(1.0, small, out=small)
    mul(enb, enb, out=tmp)
    add(small, tmp, out=tmp)
    sqrt(tmp, out=tmp)
    return div(out, tmp, out=out)
