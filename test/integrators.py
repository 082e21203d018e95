"""An independent integrator for the models' exact-step tests."""

import numpy as np


def rk4(qdot, q, h, n=2000):
    """Fine classical RK4 of q' = qdot(q) over h in n steps."""
    q = np.array(q, float)
    dt = h / n
    for _ in range(n):
        k1 = qdot(q)
        k2 = qdot(q + 0.5 * dt * k1)
        k3 = qdot(q + 0.5 * dt * k2)
        k4 = qdot(q + dt * k3)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q
