"""Run one engine call in a fresh process and report its real peak memory beside the estimate (JSON on stdout).

The peak is the growth of the resident set's high-water mark over the call: /proc/self/clear_refs resets
VmHWM to the current VmRSS just before it (Linux), so imports and the scenario build do not count.
Usage: python memory_child.py '{"engine": "batched", "histories": true, "members": 1, "overrides": {...}}'
(engine: batched, reference or analyze, the last with "skip": [...]).
"""

import gc
import json
import sys

from mixed_coord.core import memory
from mixed_coord.core.scenario import load_scenario

ARRAYS = ("t", "q", "q_ref", "e", "inputs", "twists", "coupling", "received")


def status() -> dict:
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(("VmHWM:", "VmRSS:")):
                key, val = line.split(":")
                out[key] = int(val.split()[0]) * 1024
    return out


def main(spec: dict) -> dict:
    over = spec.get("overrides", {})
    scs = [load_scenario("paper", {**over, "communication.seed": s}) for s in range(spec.get("members", 1))]
    if spec["engine"] == "analyze":
        from mixed_coord.analysis.analyze import analyze, check_memory

        skip = tuple(spec.get("skip", ()))
        est = check_memory(scs[0], skip)
        run = lambda: analyze(scs[0], skip=skip)  # noqa: E731
    elif spec["engine"] == "reference":
        from mixed_coord.sim.engine import simulate

        est = memory.check_reference_run(scs[0])
        run = lambda: [simulate(scs[0])]  # noqa: E731
    else:
        from mixed_coord.sim.batched import simulate_batch

        hist = bool(spec.get("histories"))
        est = memory.check_batch(scs, hist)
        run = lambda: simulate_batch(scs, histories=hist)  # noqa: E731
    gc.collect()
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    before = status()["VmRSS"]
    out = run()
    peak = status()["VmHWM"] - before
    nbytes = sum(getattr(r, k).nbytes for r in out for k in ARRAYS) if isinstance(out, list) else 0
    status_of = (
        [r.meta["status"] for r in out]
        if isinstance(out, list)
        else list(out.status)
        if hasattr(out, "status")
        else ["completed"]
    )
    return {
        "peak": peak,
        "estimate": est.total,
        "parts": dict(est.parts),
        "describe": est.describe(),
        "result_nbytes": nbytes,
        "status": status_of,
    }


if __name__ == "__main__":
    print(json.dumps(main(json.loads(sys.argv[1]))))
