"""The linearised sampled loop: closed-form eigenvalues, the buffer against a direct full-state difference,
and the two spectral-radius methods against each other."""

import numpy as np
import pytest

from mixed_coord.analysis.linear import (
    StepMap,
    augmented,
    count_outside,
    delay_polynomial,
    frozen_blocks,
    spectral_radius,
)
from mixed_coord.core.scenario import load_scenario
from mixed_coord.core.topology import TOPOLOGIES


def _laplacian(name, m):
    L = np.zeros((m, m))
    for i, j in TOPOLOGIES.get(name)(m):
        L[i - 1, j - 1] = L[j - 1, i - 1] = -1.0
    return L + np.diag(-L.sum(1))


@pytest.mark.parametrize(
    "topology,m,kx,ky,ko",
    [
        ("complete", 4, 0.06, 10.0, (2.0, 1.0, 1.0)),
        ("ring", 5, 1.3, 4.0, (0.7, 2.5, 1.9)),
        ("path", 4, 3.0, 0.2, (1.1, 0.4, 3.0)),
        ("star", 6, 0.5, 7.5, (2.0, 1.0, 0.6)),
    ],
)
def test_omni_consensus_eigenvalues_are_minus_K_plus_kL(topology, m, kx, ky, ko):
    sc = load_scenario(
        "paper",
        {
            "robots.types": "-".join("o" * m),
            "coupling.law": "consensus",
            "communication.topology": topology,
            "coupling.k_x": kx,
            "coupling.k_y": ky,
            "gains.omni": {"k_x": ko[0], "k_y": ko[1], "k_theta": ko[2]},
            "time.steps": 300,
            "perturbations": [],
            "reference.formation": {"kind": "circle"},
            "robots.initial_offsets_m": [[0.1, -0.05]] * m,
        },
    )
    b = frozen_blocks(StepMap(sc), 137)
    mu = np.linalg.eigvals(augmented(b, sc.link_delay_steps))
    lam = (mu - 1.0) / sc.ts_s
    L = _laplacian(topology, m)
    want = np.concatenate(
        [
            np.linalg.eigvalsh(ko[0] * np.eye(m) + kx * L),
            np.linalg.eigvalsh(ko[1] * np.eye(m) + ky * L),
            np.full(m, ko[2]),
        ]
    )
    assert np.max(np.abs(lam.imag)) < 1e-6
    assert np.max(np.abs(np.sort(-lam.real) - np.sort(want))) < 1e-6


def test_buffered_matrix_equals_difference_of_the_full_state_map():
    """augmented() (blocks + shift) against central differences of the step with the buffer as explicit states."""
    sc = load_scenario(
        "paper",
        {
            "coupling.law": "consensus",
            "communication.topology": "ring",
            "time.steps": 300,
            "perturbations": [],
            "communication.link_tau_s": [{"between": [1, 2], "tau_s": 0.03}],
            "communication.tau_s": 0.01,
        },
    )
    step = StepMap(sc)
    k = 120
    delays = list(sc.link_delay_steps)
    D = max(delays)
    m, L = sc.m, len(sc.topology.links)
    n = 3 * m + 2 * m * D

    def full(z):  # z (P, n) -> (P, n)
        dq = z[:, : 3 * m].reshape(-1, m, 3)
        hist = z[:, 3 * m :].reshape(-1, D, m, 2)
        # the current shared values, from the pose (the map evaluated once with zero neighbour values)
        _, s_now = step(k, dq, np.zeros((z.shape[0], L, 2)))
        enb = np.stack(
            [s_now[:, j] if d == 0 else hist[:, d - 1, j] for (_, j), d in zip(sc.topology.links, delays)], 1
        )
        nxt, _ = step(k, dq, enb)
        new_hist = np.concatenate([s_now[:, None], hist[:, :-1]], 1)
        return np.concatenate([nxt.reshape(-1, 3 * m), new_hist.reshape(-1, 2 * m * D)], 1)

    eps = 1e-6
    I = np.eye(n) * eps
    J_direct = ((full(I) - full(-I)) / (2 * eps)).T
    J = augmented(frozen_blocks(step, k), delays)
    assert J.shape == (n, n)
    assert np.max(np.abs(J - J_direct)) < 1e-7


@pytest.mark.parametrize("d", [0, 1, 3, 7])
def test_argument_principle_matches_dense_eigenvalues(d):
    sc = load_scenario(
        "paper",
        {
            "coupling.law": "consensus",
            "coupling.k_y": 3.0,
            "communication.topology": "ring",
            "time.steps": 300,
            "perturbations": [],
        },
    )
    b = frozen_blocks(StepMap(sc), 50)
    delays = [d] * len(b.links)
    mu = np.abs(np.linalg.eigvals(augmented(b, delays)))
    A1, Ms = delay_polynomial(b, delays)
    for r in (0.3, 0.9, 0.995, 0.9985, 1.0):
        assert count_outside(A1, Ms, r) == int(np.sum(mu > r))
    assert spectral_radius(b, delays, method="winding", tol=1e-10) == pytest.approx(mu.max(), abs=1e-8)


def test_paper_coupling_vanishes_to_first_order():
    sc = load_scenario("paper", {"time.steps": 200, "perturbations": []})
    b = frozen_blocks(StepMap(sc), 10)
    b0 = frozen_blocks(StepMap(sc, law="paper", present=np.zeros(len(sc.topology.links), bool)), 10)
    assert not np.any(b.E)
    assert np.array_equal(b.A, b0.A)
