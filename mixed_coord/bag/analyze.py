"""Every metric of a run, recomputed from its bag, next to what the bag's ``/formation/metrics`` said.

The recomputation is :func:`mixed_coord.core.metrics.summarize` of
:func:`~mixed_coord.bag.convert.bag_to_result` with the scenario's
perturbations (p_form, per-robot RMS and maximum position error, re-settling
times), plus statistics of V(t) = Σ_i e_iᵀ e_i and φ(t) = −Σ_i e_iᵀ (c_i, 0).
The recorded side is the running P_T^form, V and φ the supervisor (or
:func:`~mixed_coord.bag.convert.result_to_bag`) published per sample; the
differences show whether the recorder and the offline metric agree.
"""

from __future__ import annotations

import numpy as np

from ..core import topics as tp
from ..core.metrics import complete_samples, coupling_power, lyapunov, pair_distance_errors, robot_table, summarize
from ..core.scenario import Scenario, scenario_from_dict
from .convert import bag_to_result
from .reader import open_bag


def series_stats(t, x) -> dict | None:
    """min, max, mean, final, max |x| and the time of max |x| of a series, ignoring NaN.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times (s).
    x : ndarray, shape (n,)

    Returns
    -------
    dict or None
        None if no sample is finite.
    """
    x = np.asarray(x, float)
    ok = np.isfinite(x)
    if not ok.any():
        return None
    xs, ts = x[ok], np.asarray(t, float)[ok]
    n = int(np.argmax(np.abs(xs)))
    return {
        "min": float(xs.min()),
        "max": float(xs.max()),
        "mean": float(xs.mean()),
        "final": float(xs[-1]),
        "max_abs": float(abs(xs[n])),
        "t_max_abs_s": float(ts[n]),
        "samples": int(ok.sum()),
    }


def running_p_form(q, q_ref, complete=None) -> np.ndarray:
    """(T,) P^form over samples 0..k for every k (what ``/formation/metrics`` carries), m.

    ``complete`` (T,) bool: count only these samples (those where every robot is present), as the
    supervisor does; NaN until the first.
    """
    d = pair_distance_errors(q, q_ref)
    if complete is None:
        n = np.arange(1, d.shape[0] + 1)
    else:
        d = np.where(complete[:, None], d, 0.0)
        n = np.cumsum(complete)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean2 = np.cumsum(d * d, axis=0) / n[:, None]
    return np.sum(np.sqrt(mean2), axis=-1)


def recorded_metrics(path) -> dict | None:
    """The bag's ``/formation/metrics`` as arrays: sample_index, p_form, lyapunov_v, coupling_power, samples."""
    rows = [
        (m.message.sample_index, m.message.p_form, m.message.lyapunov_v, m.message.coupling_power, m.message.samples)
        for m in open_bag(path, topics=[tp.METRICS_TOPIC])
    ]
    if not rows:
        return None
    rows.sort(key=lambda r: r[0])
    cols = list(zip(*rows))
    return {
        "sample_index": np.array(cols[0], dtype=np.int64),
        "p_form": np.array(cols[1], float),
        "lyapunov_v": np.array(cols[2], float),
        "coupling_power": np.array(cols[3], float),
        "samples": np.array(cols[4], dtype=np.int64),
    }


def _max_abs_diff(a, b) -> float | None:
    d = np.abs(np.asarray(a, float) - np.asarray(b, float))
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else None


def analyze_bag(path, scenario: Scenario | None = None) -> dict:
    """Recompute every metric of a bag and compare it with the recorded metrics.

    Parameters
    ----------
    path : str or Path
        A mixed_coord bag (finished or recovered).
    scenario : Scenario, optional
        Default: the scenario the bag records.

    Returns
    -------
    dict
        ``bag``, ``scenario``, ``types``, ``topology``, ``formation``,
        ``tau_s``, ``engine``; every key of ``summarize`` (``p_form``,
        ``samples``, ``rms_position_error_m``, ``max_position_error_m``,
        ``status``, re-settling times); ``gaps``; ``p_form_complete_samples``
        (the same as ``p_form``, which is taken over the samples where every
        robot is present, ``complete_samples`` of them); ``lyapunov`` and ``coupling_power``
        (:func:`series_stats`); ``recorded`` (last ``/formation/metrics``
        message: ``p_form``, ``sample_index``, ``samples``, ``lyapunov_v``,
        ``coupling_power``; None if the bag has none) and ``difference``
        (recomputed − recorded ``p_form``, and the largest deviations of the
        running p_form, V and φ over all recorded samples).
    """
    result = bag_to_result(path, scenario)
    sc = scenario if scenario is not None else scenario_from_dict(result.meta["scenario"])
    T = result.q.shape[0]
    out = {
        "bag": str(path),
        "scenario": sc.name,
        "types": sc.type_string,
        "topology": sc.topology.name,
        "formation": sc.formation.name,
        "tau_s": sc.tau_s,
        "engine": result.meta.get("engine"),
    }
    out.update(summarize(result, sc.perturbations, sc.ts_s))
    out["gaps"] = result.meta.get("gaps", {})
    out["p_form_complete_samples"] = out["p_form"]
    V = lyapunov(result.e)
    phi = coupling_power(result.e[: T - 1], result.coupling)
    out["lyapunov"] = series_stats(result.t, V)
    out["coupling_power"] = series_stats(result.t[: T - 1], phi)
    rec = recorded_metrics(path)
    if rec is None:
        out["recorded"] = None
        out["difference"] = None
        return out
    last = int(np.argmax(rec["sample_index"]))
    out["recorded"] = {
        "p_form": float(rec["p_form"][last]),
        "sample_index": int(rec["sample_index"][last]),
        "samples": int(rec["samples"][last]),
        "lyapunov_v": float(rec["lyapunov_v"][last]),
        "coupling_power": float(rec["coupling_power"][last]),
    }
    k = rec["sample_index"]
    inside = k < T
    complete = complete_samples(result)
    running = running_p_form(result.q, result.q_ref, None if complete is Ellipsis else complete)
    phi_full = np.append(phi, np.nan)  # no command, hence no φ, at the last sample
    out["difference"] = {
        "p_form": out["p_form"] - out["recorded"]["p_form"],
        "running_p_form_max_abs": _max_abs_diff(running[k[inside]], rec["p_form"][inside]),
        "lyapunov_max_abs": _max_abs_diff(V[k[inside]], rec["lyapunov_v"][inside]),
        "coupling_power_max_abs": _max_abs_diff(phi_full[k[inside]], rec["coupling_power"][inside]),
        "recorded_samples_beyond_result": int((~inside).sum()),
    }
    return out


def _fmt(v, spec=".6g") -> str:
    if v is None:
        return "-"
    if v == "inf":
        return "never"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


def _over(a: dict) -> str:
    """'6001 samples', or '5890 of 6001 samples (where every robot is present)'."""
    n, c = a["samples"], a.get("complete_samples", a["samples"])
    return f"{n} samples" if c == n else f"{c} of {n} samples (where every robot is present)"


def format_analysis(a: dict) -> str:
    """``analyze_bag``'s report as the text ``mixed-coord bag analyze`` prints."""
    lines = [
        f"bag {a['bag']}: scenario {a['scenario']}, types {a['types']}, topology {a['topology']}, "
        f"formation {a['formation']}, tau {a['tau_s']:g} s, engine {a['engine']}",
        f"P_T^form = {a['p_form']:.12g} m recomputed over {_over(a)} ({a['status']})",
    ]
    if a.get("message"):
        lines.append(f"  {a['message']}")
    rec, diff = a.get("recorded"), a.get("difference")
    if rec is not None:
        lines.append(
            f"P_T^form = {rec['p_form']:.12g} m recorded on {tp.METRICS_TOPIC} at sample "
            f"{rec['sample_index']} ({rec['samples']} samples); recomputed - recorded = {diff['p_form']:.3g} m"
        )
        lines.append(
            f"  largest deviation over all samples: running p_form {_fmt(diff['running_p_form_max_abs'], '.3g')}, "
            f"V {_fmt(diff['lyapunov_max_abs'], '.3g')}, phi {_fmt(diff['coupling_power_max_abs'], '.3g')}"
        )
    else:
        lines.append(f"the bag has no {tp.METRICS_TOPIC} to compare with")
    for name, label in (("lyapunov", "V(t)"), ("coupling_power", "phi(t)")):
        s = a.get(name)
        if s:
            lines.append(
                f"{label:>7}: min {s['min']:.6g}, max {s['max']:.6g}, mean {s['mean']:.6g}, final "
                f"{s['final']:.6g}, max |.| {s['max_abs']:.6g} at t = {s['t_max_abs_s']:.4g} s"
            )
    lines += robot_table(a, a["types"].split("-"), label_width=5)
    return "\n".join(lines)
