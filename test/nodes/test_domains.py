"""The test run's ROS domains (rosutil.private_domain): two xdist workers never draw the same one."""

import rosutil


def _draws(monkeypatch, worker: int, workers: int, n: int) -> list:
    monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{worker}")
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", str(workers))
    monkeypatch.setenv("PYTEST_XDIST_TESTRUNUID", "0123456789abcdef")
    return [rosutil.private_domain() for _ in range(n)]


def test_two_workers_draw_disjoint_domains_in_turn(monkeypatch):
    a, b = _draws(monkeypatch, 0, 2, 200), _draws(monkeypatch, 1, 2, 200)
    assert set(a).isdisjoint(b) and set(a) | set(b) <= set(rosutil.DOMAINS)
    assert len(set(a[:50])) == 50 and len(set(b[:50])) == 50  # a worker's next 50 graphs: 50 domains


def test_more_workers_than_domains_still_draw_valid_ones(monkeypatch):
    assert set(_draws(monkeypatch, 150, 300, 5)) <= set(rosutil.DOMAINS)
