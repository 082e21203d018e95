"""`mixed-coord analyze`: every analysis of one scenario, as a mapping and as a readable report."""

from __future__ import annotations

import math
import time

import numpy as np

from ..core import memory
from ..core.laws import COUPLINGS
from ..core.scenario import Scenario
from .energy import theorem_runs, theorem_statement
from .floquet import MAX_PERIOD_SAMPLES, PeriodicLoop, path_period_s, single_thread_blas
from .margin import CHECK_MAX_STEPS, MAX_STATES, SCAN_BATCH, FrozenLoop, delay_margin
from .sensitivity import sensitivity
from .variants import drive_away_cases, push_cases

SECTIONS = ("theorems", "linear", "margin", "check", "sensitivity")
LAWS = ("paper", "consensus", "consensus-saturated")


def horizon_samples(sc: Scenario) -> int:
    """The monodromy horizon :func:`~mixed_coord.analysis.floquet.horizon` will choose, without building
    anything: the reference period in samples where it is a whole number up to MAX_PERIOD_SAMPLES, else N."""
    period = path_period_s(sc.path)
    if period is None:
        return int(sc.steps)
    h = period / sc.ts_s
    H = int(round(h))
    return H if 1 <= H <= MAX_PERIOD_SAMPLES and abs(h - H) <= 1e-6 * max(1.0, h) else int(sc.steps)


def memory_estimate(sc: Scenario, skip=(), check_steps=None, grid: int = 60) -> memory.Estimate:
    """What :func:`analyze` will allocate (:func:`mixed_coord.core.memory.analysis_estimate`)."""
    m, N, L = sc.m, sc.steps, len(sc.topology.links)
    random = sc.channels.random
    members = 2 * (len(drive_away_cases(sc)) + len(push_cases(sc)))
    G = memory.max_neighbours(sc)
    sens = memory.batched_estimate(
        members,
        N,
        m,
        G,
        L,
        max(memory.link_delays(sc) + [0]),
        channels=random,
        pending_realisations=members if random else 0,
        pairs=len(sc.metric_pairs),
        predict=sc.channels.stale_policy == "predict",
    )
    sens = sens.plus(
        "scenario variants",
        members
        * (memory.SCENARIO_OBJECT_BASE + memory.SCENARIO_OBJECT_PER_ROBOT * m + memory.SCENARIO_OBJECT_PER_LINK * L),
    )
    n_check = 0 if "check" in skip else int(check_steps or CHECK_MAX_STEPS)
    return memory.analysis_estimate(
        N,
        m,
        L,
        horizon_samples(sc),
        tuple(x for x in SECTIONS if x not in skip),
        sc.link_delay_steps,
        random,
        sc.channels.stale_policy == "predict",
        n_check,
        sens,
        3 * memory.F * SCAN_BATCH * MAX_STATES**2,
        grid,
    )


def check_memory(sc: Scenario, skip=(), check_steps=None, grid: int = 60, limit=None) -> memory.Estimate:
    """Refuse an analysis that would not fit in memory, before it starts (exit 2 on the command line)."""
    est = memory_estimate(sc, skip, check_steps, grid)
    big = max(est.parts, key=lambda p: p[1])[0] if est.parts else ""
    if big == "margin check runs" and check_steps:
        return memory.check(est, limit, "--check-steps", int(check_steps), hint="use fewer check steps")
    if big.endswith("frozen-time blocks"):
        return memory.check(est, limit, "--grid", int(grid), hint="use fewer grid samples")
    return memory.check(
        est, limit, "time.steps", sc.steps, hint="use fewer steps or robots, or --skip the parts that need them"
    )


def analyze(
    sc: Scenario, max_delay: int = 200, grid: int = 60, laws=LAWS, skip=(), check_steps=None, progress=None
) -> dict:
    """Run the analyses not in ``skip`` (names in :data:`SECTIONS`); returns a JSON-ready mapping.

    Raises
    ------
    ConfigError
        If it would need more memory than is available (:func:`check_memory`), before anything runs.
    """
    check_memory(sc, skip, check_steps, grid)
    say = progress or (lambda msg: None)
    out: dict = {
        "scenario": sc.name,
        "types": sc.type_string,
        "topology": sc.topology.name,
        "law": sc.coupling_law,
        "sharing": sc.sharing,
        "omni_injection": sc.omni_injection,
        "ts_s": sc.ts_s,
        "steps": sc.steps,
        "link_delay_samples": list(sc.link_delay_steps),
        "coupling_gains": list(sc.coupling_gains),
        "timings_s": {},
    }
    if "theorems" not in skip:
        t0 = time.perf_counter()
        say("V(t) and φ(t) along reference-engine runs (Theorems 1 and 2)")
        th = theorem_runs(sc)
        out["theorems"] = {
            k: ({kk: vv for kk, vv in v.items() if kk not in ("t", "V", "phi")} if isinstance(v, dict) else v)
            for k, v in th.items()
        }
        out["theorems"]["statements"] = theorem_statement(th)
        out["_series"] = {k: {"t": th[k]["t"], "V": th[k]["V"], "phi": th[k]["phi"]} for k in ("theorem1", "theorem2")}
        out["timings_s"]["theorems"] = time.perf_counter() - t0
    if "linear" not in skip:
        t0 = time.perf_counter()
        say(
            f"linearisation at every sample of the horizon (monodromy) and at {grid} sample times (frozen), "
            "the scenario's own delays"
        )
        delays = list(sc.link_delay_steps)
        with single_thread_blas():
            pl = PeriodicLoop(sc)
            fl = pl.rate(delays)
            loop = FrozenLoop(sc, None, grid=grid)
            rho = loop.radii(delays)
        out["linear"] = {
            "law": sc.coupling_law,
            "delays_samples": delays,
            "states": 3 * sc.m + 2 * sc.m * max(delays + [0]),
            "horizon_samples": pl.H,
            "periodic": pl.periodic,
            "period_s": pl.period_s,
            "horizon_note": pl.note,
            "lambda_max": fl["lambda_max"],
            "rho_bar": fl["rho_bar"],
            "log_rho_monodromy": fl["log_rho"],
            "log_multipliers": fl["log_multipliers"],
            "stable": bool(fl["lambda_max"] < 0.0),
            "t_s": (loop.times * sc.ts_s).tolist(),
            "rho": rho.tolist(),
            "rho_max": float(rho.max()),
            "rho_min": float(rho.min()),
            "t_of_max_s": float(loop.times[int(np.argmax(rho))] * sc.ts_s),
            "stable_frozen": bool(rho.max() < 1.0),
            "channels_random": bool(sc.channels.random),
        }
        b0 = loop.blocks(delays)[int(np.argmax(rho))]
        from .linear import augmented, predict_rotations

        J = augmented(
            b0, delays, predict_rotations(sc, b0.k, delays) if sc.channels.stale_policy == "predict" else None
        )
        if J.shape[0] <= 300:
            with single_thread_blas():
                mu = np.linalg.eigvals(J)
            mu = mu[np.argsort(-np.abs(mu))]
            out["linear"]["eigenvalues_at_max"] = [[float(z.real), float(z.imag)] for z in mu[:12]]
        out["timings_s"]["linear"] = time.perf_counter() - t0
    if "margin" not in skip:
        out["margins"] = []
        for law in laws:
            COUPLINGS.get(law, "--laws")
            t0 = time.perf_counter()
            say(
                f"delay margin, law {law}: d = 0..{max_delay} (monodromy; frozen time as extra information)"
                + ("" if "check" in skip else ", then the nonlinear check")
            )
            mg = delay_margin(
                sc,
                law,
                max_delay=max_delay,
                grid=grid,
                check="check" not in skip,
                check_steps=check_steps,
                check_max_steps=CHECK_MAX_STEPS,
            )
            mg["lambda_by_delay"] = {str(k): v for k, v in sorted(mg["lambda_by_delay"].items())}
            mg["seconds"] = time.perf_counter() - t0
            out["margins"].append(mg)
    if "sensitivity" not in skip:
        t0 = time.perf_counter()
        say("perturbation-direction sensitivity (drive-aways and pushes in ±x, ±y), coupled and k = 0")
        out["sensitivity"] = sensitivity(sc)
        out["timings_s"]["sensitivity"] = time.perf_counter() - t0
    return out


def _f(x, spec=".6g"):
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("nan" if math.isnan(x) else "-inf")
    return format(x, spec)


def report(a: dict) -> str:
    """The readable text report of :func:`analyze`'s mapping."""
    L = [
        f"scenario {a['scenario']}: types {a['types']}, topology {a['topology']}, law {a['law']}, "
        f"sharing {a['sharing']}, omni injection {a['omni_injection']}, Ts = {a['ts_s']:g} s, {a['steps']} steps, "
        f"link delays {sorted(set(a['link_delay_samples'])) or '-'} samples, gains k_x, k_y = "
        f"{a['coupling_gains'][0]:g}, {a['coupling_gains'][1]:g}"
    ]
    if "theorems" in a:
        L += ["", "== V(t) and coupling power φ(t) = −Σ_i e_iᵀ c_i (reference engine) =="]
        L += [f"- {s}" for s in a["theorems"]["statements"]]
    if "linear" in a:
        lin = a["linear"]
        hz = (
            f"one reference period, {lin['horizon_samples']} samples"
            if lin["periodic"]
            else f"the run, {lin['horizon_samples']} samples: {lin['horizon_note']}"
        )
        L += [
            "",
            "== Linearised sampled loop ==",
            f"states: 3m pose deviations + 2m·D buffered shared errors = {lin['states']} "
            f"(D = {max(lin['delays_samples'] + [0])}); law {lin['law']}",
            f"monodromy Φ = J_(H−1)···J_0 over {hz}: λ_max = log ρ(Φ)/H = {lin['lambda_max']:.6g} per sample "
            f"(ρ̄ = {lin['rho_bar']:.9f}, log ρ(Φ) = {lin['log_rho_monodromy']:.6g}): "
            f"{'STABLE' if lin['stable'] else 'NOT stable'} (λ_max {'<' if lin['stable'] else '>='} 0)",
            f"frozen time (extra information, {len(lin['rho'])} sample times): spectral radius max "
            f"{lin['rho_max']:.9f} (t = {lin['t_of_max_s']:g} s), min {lin['rho_min']:.9f}; "
            f"{'below 1 at every sample' if lin['stable_frozen'] else 'NOT below 1 everywhere'}",
            "  frozen time: each one-step Jacobian held as if the loop stopped varying; it neither proves nor",
            "  disproves stability of the time-varying loop, which λ_max decides (to first order).",
        ]
        if lin.get("channels_random"):
            L.append("  the scenario's jitter/loss is not in the linearisation (constant link delays only)")
        if "eigenvalues_at_max" in lin:
            ev = ", ".join(f"{complex(r, i):.6g}" for r, i in lin["eigenvalues_at_max"][:6])
            L.append(f"  largest frozen-time eigenvalues there: {ev}")
        step = max(1, len(lin["rho"]) // 12)
        L.append("  t (s) : ρ   " + "  ".join(f"{t:g}:{r:.6f}" for t, r in list(zip(lin["t_s"], lin["rho"]))[::step]))
    if "margins" in a:
        L += ["", "== Delay margin (uniform delay d, λ_max < 0 for 0..d) and nonlinear check =="]
        L.append(
            f"{'law':<20} {'margin (samples)':>16} {'margin (s)':>10} {'λ_max at margin':>16} "
            f"{'λ_max at +1':>12}  nonlinear check (measured growth/sample vs λ_max)"
        )
        for mg in a["margins"]:
            if mg["margin_samples"] is not None:
                ms, mt = str(mg["margin_samples"]), _f(mg["margin_s"], "g")
            elif mg["found"]:
                ms, mt = "unstable at 0", "-"
            else:
                ms, mt = f"none <= {mg['searched_up_to']}", "-"
            chk = mg.get("check")
            if chk:
                c0, c1 = chk["at_margin"], chk["beyond"]
                cs = (
                    f"d={c0['delay_samples']}: {c0['verdict']} ({_f(c0['growth_per_sample'], '.4g')} vs "
                    f"{_f(c0['lambda'], '.4g')}); d={c1['delay_samples']}: {c1['verdict']} "
                    f"({_f(c1['growth_per_sample'], '.4g')} vs {_f(c1['lambda'], '.4g')}); "
                    f"{'the margin separates them' if chk['separates'] else 'the margin does NOT separate them'}"
                    f" ({c0['steps']} samples per run, {c0['method']}"
                )
                if not (c0["resolvable"] and c1["resolvable"]):
                    cs += "; λ_max predicts less than e^0.5 growth or decay over the fit"
                cs += ")"
            else:
                cs = "no margin to check" if "check" in mg else "-"
            L.append(
                f"{mg['law']:<20} {ms:>16} {mt:>10} {_f(mg['lambda_at_margin'], '.6g'):>16} "
                f"{_f(mg['lambda_beyond'], '.6g'):>12}  {cs}"
            )
            L.append(f"{'':<20} {mg['reason']}")
            fr = mg.get("frozen")
            if fr:
                fm = (
                    f"{fr['margin_samples']} samples"
                    if fr["margin_samples"] is not None
                    else ("unstable at 0" if fr["first_unstable"] == 0 else "none found")
                )
                L.append(
                    f"{'':<20} frozen time (extra information): margin {fm}; largest frozen-time ρ "
                    f"{_f(fr['rho_at_margin'], '.6f')} at it, {_f(fr['rho_at_next'], '.6f')} beyond"
                    + (f"; small-gain bound {fr['small_gain_bound']:.4g}" if fr.get("small_gain_bound") else "")
                )
    if "sensitivity" in a:
        s = a["sensitivity"]
        L += [
            "",
            f"== Perturbation-direction sensitivity: P_T^form, drive-away or push at {_f(s['speed_mps'], 'g')} m/s "
            f"over steps {s['window'][0]}..{s['window'][1]} (engine {s['engine']}) ==",
        ]
        if s.get("note"):
            L.append(f"note: {s['note']}")
        L.append(
            "drive-away: the body twist (±v, 0, 0) or, omni robots only, (0, ±v, 0) replaces the law; "
            "push: the world velocity is added"
        )
        L.append(f"{'robot':>5} {'type':>8} {'kind':>10} {'dir':>4} {'coupled':>12} {'k = 0':>12} {'ratio':>8}")
        for r in s["rows"]:
            L.append(
                f"{r['robot']:>5} {r['type']:>8} {r['kind']:>10} {r['direction']:>4} "
                f"{_f(r['p_form_coupled'], '12.6f'):>12} "
                f"{_f(r['p_form_uncoupled'], '12.6f'):>12} {_f(r['ratio'], '8.4f'):>8}"
            )
    return "\n".join(L)
