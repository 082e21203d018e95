"""The bag writer's fast message path writes the very bytes mcap's own ``Writer.add_message`` writes."""

import random

from mixed_coord.bag.mcap_fast import FastMessages
from mixed_coord.bag.writer import BagWriter


def _write(path, fast: bool, seed: int = 3) -> bytes:
    rng = random.Random(seed)
    w = BagWriter(path, chunk_size_bytes=4096, flush_interval_s=None)
    topics = [w.add_topic(f"/robot_{i}/odom", "nav_msgs/msg/Odometry") for i in range(1, 6)]
    topics.append(w.add_topic("/clock", "rosgraph_msgs/msg/Clock"))
    if not fast:
        w._fast = False  # mcap's add_message for every message
    for n in range(3000):
        data = bytes([0, 1, 0, 0]) + rng.randbytes(rng.randrange(0, 700))
        t = 10_000_000 * (n // 7) + rng.randrange(0, 3)  # not monotonic within a sample
        w.write(topics[rng.randrange(len(topics))], data, t, t + rng.randrange(0, 5))
        if n % 1000 == 999:
            w.flush(metadata=False)  # a chunk cut short, as the supervisor's periodic flush does
    assert (w._fast is not False) == fast
    w.close()
    return w.mcap_path.read_bytes()


def test_fast_path_writes_the_same_file(tmp_path):
    fast = _write(tmp_path / "fast" / "bag", True)  # the same folder name: the bag's metadata names its file
    slow = _write(tmp_path / "slow" / "bag", False)
    assert len(fast) > 100_000 and fast == slow


def test_fast_path_refuses_an_unchunked_writer(tmp_path):
    import io

    from mcap.writer import Writer

    w = Writer(io.BytesIO(), use_chunking=False)
    w.start()
    assert FastMessages.of(w) is None
