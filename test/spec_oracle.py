"""An independent, deliberately plain implementation of docs/paper-study.md.

It imports nothing from mixed_coord: it is written straight from the spec, as
a test oracle for the package's engines (grid points must agree to 1e-9).
"""

import math

import numpy as np

TS = 0.01
N = 6000
A_, B_, OM = 2.0, 1.0, 2 * math.pi / 60
ALPHA, L = math.pi / 3, 0.2
KXU, KYU, KTU = 0.4, 100.0, 0.5
KXO, KYO, KTO = 2.0, 1.0, 1.0
KX, KY = 0.06, 10.0
TOPOS = {
    "complete": [(1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4)],
    "path": [(1, 2), (2, 3), (3, 4)],
    "ring": [(1, 2), (2, 3), (3, 4), (4, 1)],
    "star": [(1, 2), (1, 3), (1, 4)],
    "pairs": [(1, 2), (3, 4)],
    "cross-pairs": [(1, 3), (2, 4)],
    "none": [],
}
OFFS = [(0.1, -0.1), (-0.1, 0.1), (0.1, 0.1), (-0.1, -0.1)]
TRI = [(0.5, 0.0), (-0.25, 0.25 * math.sqrt(3)), (-0.25, -0.25 * math.sqrt(3)), (0.0, 0.0)]


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def centre(t):
    return (
        A_ * math.sin(OM * t),
        B_ * math.sin(2 * OM * t),
        A_ * OM * math.cos(OM * t),
        2 * B_ * OM * math.cos(2 * OM * t),
        -A_ * OM**2 * math.sin(OM * t),
        -4 * B_ * OM**2 * math.sin(2 * OM * t),
    )


def ref(i, t, formation):
    if formation == "triangle":
        x, y, xd, yd, xdd, ydd = centre(t)
        x += TRI[i][0]
        y += TRI[i][1]
    else:
        x, y, xd, yd, xdd, ydd = centre(t - i * 2.0)
    return x, y, xd, yd, xdd, ydd


def run(types, topology, formation, tau, steps=N):
    """types like 'o-u-u-o'; returns (p_form, positions (steps+1, 4, 2))."""
    ty = types.split("-")
    m = 4
    nb = {i: [] for i in range(m)}
    for a, b in TOPOS[topology]:
        nb[a - 1].append(b - 1)
        nb[b - 1].append(a - 1)
    d = 0 if tau == 0 else math.ceil(tau / TS - 1e-9)
    ca, sa = math.cos(ALPHA), math.sin(ALPHA)
    Bm = np.array([[-ca, -ca, 1], [sa, -sa, 0], [1 / L, 1 / L, 1 / L]])
    Binv = np.linalg.inv(Bm)
    st = []
    for i in range(m):
        x, y, xd, yd, _, _ = ref(i, 0.0, formation)
        th = math.atan2(yd, xd) if ty[i] == "u" else 0.0
        st.append([x + OFFS[i][0], y + OFFS[i][1], th])
    hist_e = []
    pos = np.zeros((steps + 1, m, 2))
    rpos = np.zeros((steps + 1, m, 2))
    for k in range(steps + 1):
        t = k * TS
        es, refs = [], []
        for i in range(m):
            x, y, xd, yd, xdd, ydd = ref(i, t, formation)
            X, Y, TH = st[i]
            if ty[i] == "u":
                thr = math.atan2(yd, xd)
                dx, dy = x - X, y - Y
                e = (math.cos(TH) * dx + math.sin(TH) * dy, -math.sin(TH) * dx + math.cos(TH) * dy, wrap(thr - TH))
            else:
                e = (x - X, y - Y, wrap(0.0 - TH))
            es.append(e)
            refs.append((x, y, xd, yd, xdd, ydd))
            pos[k, i] = (X, Y)
            rpos[k, i] = (x, y)
        hist_e.append(es)
        if k == steps:
            break
        for i in range(m):
            e = es[i]
            c = [0.0, 0.0]
            if k - d >= 0:
                for j in nb[i]:
                    ej = hist_e[k - d][j]
                    for a, kk in ((0, KX), (1, KY)):
                        c[a] += kk * ej[a] * (e[a] - ej[a]) / math.sqrt(1 + e[a] ** 2 + ej[a] ** 2)
            x, y, xd, yd, xdd, ydd = refs[i]
            drive = (i == 1 and 1500 <= k < 1700) or (i == 3 and 3500 <= k < 3700)
            X, Y, TH = st[i]
            if ty[i] == "u":
                if drive:
                    u, s, r = 0.5, 0.0, 0.0
                else:
                    vr = math.hypot(xd, yd)
                    wr = (xd * ydd - yd * xdd) / vr**2
                    sinc = math.sin(e[2]) / e[2] if e[2] != 0 else 1.0
                    u = vr * math.cos(e[2]) + KXU * e[0] + c[0]
                    r = wr + KYU * vr * e[1] * sinc + KTU * e[2] + c[1]
                    s = 0.0
            else:
                if drive:
                    w = Binv @ np.array([0.5, 0.0, 0.0])
                else:
                    Aw = np.array([[math.cos(TH), -math.sin(TH), 0], [math.sin(TH), math.cos(TH), 0], [0, 0, 1]]) @ Bm
                    w = np.linalg.solve(Aw, np.array([xd + KXO * e[0] + c[0], yd + KYO * e[1] + c[1], KTO * e[2]]))
                u, s, r = Bm @ w
            h = TS
            z = r * h / 2
            sc = math.sin(z) / z if z != 0 else 1.0
            mid = TH + z
            st[i] = [
                X + h * sc * (math.cos(mid) * u - math.sin(mid) * s),
                Y + h * sc * (math.sin(mid) * u + math.cos(mid) * s),
                TH + r * h,
            ]
    pf = 0.0
    for i in range(m):
        for j in range(i + 1, m):
            dl = np.linalg.norm(rpos[:, i] - rpos[:, j], axis=1) - np.linalg.norm(pos[:, i] - pos[:, j], axis=1)
            pf += math.sqrt(np.sum(dl**2) / (steps + 1))
    return pf, pos
