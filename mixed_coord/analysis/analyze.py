"""`mixed-coord analyze`: every analysis of one scenario, as a mapping and as a readable report."""

from __future__ import annotations

import math
import time

import numpy as np

from ..core.laws import COUPLINGS
from ..core.scenario import Scenario
from .energy import theorem_runs, theorem_statement
from .margin import FrozenLoop, check_margin, delay_margin
from .sensitivity import sensitivity

SECTIONS = ("theorems", "linear", "margin", "check", "sensitivity")
LAWS = ("paper", "consensus", "consensus-saturated")


def analyze(sc: Scenario, max_delay: int = 200, grid: int = 60, laws=LAWS, skip=(), check_steps=None,
            progress=None) -> dict:
    """Run the analyses not in ``skip`` (names in :data:`SECTIONS`); returns a JSON-ready mapping."""
    say = progress or (lambda msg: None)
    out: dict = {"scenario": sc.name, "types": sc.type_string, "topology": sc.topology.name,
                 "law": sc.coupling_law, "sharing": sc.sharing, "omni_injection": sc.omni_injection,
                 "ts_s": sc.ts_s, "steps": sc.steps, "link_delay_samples": list(sc.link_delay_steps),
                 "coupling_gains": list(sc.coupling_gains), "timings_s": {}}
    if "theorems" not in skip:
        t0 = time.perf_counter()
        say("V(t) and φ(t) along reference-engine runs (Theorems 1 and 2)")
        th = theorem_runs(sc)
        out["theorems"] = {k: ({kk: vv for kk, vv in v.items() if kk not in ("t", "V", "phi")}
                               if isinstance(v, dict) else v) for k, v in th.items()}
        out["theorems"]["statements"] = theorem_statement(th)
        out["_series"] = {k: {"t": th[k]["t"], "V": th[k]["V"], "phi": th[k]["phi"]} for k in ("theorem1", "theorem2")}
        out["timings_s"]["theorems"] = time.perf_counter() - t0
    if "linear" not in skip:
        t0 = time.perf_counter()
        say(f"linearisation at {grid} sample times, the scenario's own delays")
        loop = FrozenLoop(sc, None, grid=grid)
        delays = list(sc.link_delay_steps)
        rho = loop.radii(delays)
        out["linear"] = {"law": sc.coupling_law, "delays_samples": delays,
                         "states": 3 * sc.m + 2 * sc.m * max(delays + [0]),
                         "t_s": (loop.times * sc.ts_s).tolist(), "rho": rho.tolist(),
                         "rho_max": float(rho.max()), "rho_min": float(rho.min()),
                         "t_of_max_s": float(loop.times[int(np.argmax(rho))] * sc.ts_s),
                         "stable_frozen": bool(rho.max() < 1.0),
                         "channels_random": bool(sc.channels.random)}
        b0 = loop.blocks(delays)[int(np.argmax(rho))]
        from .linear import augmented, predict_rotations

        J = augmented(b0, delays, predict_rotations(sc, b0.k, delays)
                      if sc.channels.stale_policy == "predict" else None)
        if J.shape[0] <= 300:
            mu = np.linalg.eigvals(J)
            mu = mu[np.argsort(-np.abs(mu))]
            out["linear"]["eigenvalues_at_max"] = [[float(z.real), float(z.imag)] for z in mu[:12]]
        out["timings_s"]["linear"] = time.perf_counter() - t0
    if "margin" not in skip:
        out["margins"] = []
        for law in laws:
            COUPLINGS.get(law, "--laws")
            t0 = time.perf_counter()
            say(f"delay margin, law {law}: d = 0..{max_delay}")
            loop = FrozenLoop(sc, law, grid=grid)
            mg = delay_margin(loop, max_delay)
            mg["rho_by_delay"] = {str(k): v for k, v in mg["rho_by_delay"].items()}
            if "check" not in skip:
                say(f"nonlinear check of the margin, law {law}")
                mg["check"] = check_margin(sc, mg, check_steps)
            mg["seconds"] = time.perf_counter() - t0
            out["margins"].append(mg)
    if "sensitivity" not in skip:
        t0 = time.perf_counter()
        say("perturbation-direction sensitivity (pushes in ±x, ±y), coupled and k = 0")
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
    L = [f"scenario {a['scenario']}: types {a['types']}, topology {a['topology']}, law {a['law']}, "
         f"sharing {a['sharing']}, omni injection {a['omni_injection']}, Ts = {a['ts_s']:g} s, {a['steps']} steps, "
         f"link delays {sorted(set(a['link_delay_samples'])) or '-'} samples, gains k_x, k_y = "
         f"{a['coupling_gains'][0]:g}, {a['coupling_gains'][1]:g}"]
    if "theorems" in a:
        L += ["", "== V(t) and coupling power φ(t) = −Σ_i e_iᵀ c_i (reference engine) =="]
        L += [f"- {s}" for s in a["theorems"]["statements"]]
    if "linear" in a:
        lin = a["linear"]
        L += ["", "== Linearised sampled loop (frozen time) ==",
              f"states: 3m pose deviations + 2m·D buffered shared errors = {lin['states']} "
              f"(D = {max(lin['delays_samples'] + [0])}); law {lin['law']}; {len(lin['rho'])} sample times",
              f"frozen-time spectral radius: max {lin['rho_max']:.9f} (t = {lin['t_of_max_s']:g} s), "
              f"min {lin['rho_min']:.9f}; {'below 1 at every sample' if lin['stable_frozen'] else 'NOT below 1 everywhere'}",
              "  frozen time: each one-step Jacobian taken as if the loop stopped varying; radii below 1 do not",
              "  prove the time-varying loop stable (nor does one above 1 prove it unstable) — the nonlinear",
              "  checks below are the evidence."]
        if lin.get("channels_random"):
            L.append("  the scenario's jitter/loss is not in the linearisation (constant link delays only)")
        if "eigenvalues_at_max" in lin:
            ev = ", ".join(f"{complex(r, i):.6g}" for r, i in lin["eigenvalues_at_max"][:6])
            L.append(f"  largest eigenvalues there: {ev}")
        step = max(1, len(lin["rho"]) // 12)
        L.append("  t (s) : ρ   " + "  ".join(f"{t:g}:{r:.6f}" for t, r in list(zip(lin["t_s"], lin["rho"]))[::step]))
    if "margins" in a:
        L += ["", "== Delay margin (uniform delay d, linearisation stable for 0..d) and nonlinear check =="]
        L.append(f"{'law':<20} {'margin (samples)':>16} {'margin (s)':>10} {'ρ at margin':>12} {'ρ at +1':>10}  "
                 "nonlinear check (growth/sample vs log ρ)")
        for mg in a["margins"]:
            if mg["margin_samples"] is not None:
                ms, mt = str(mg["margin_samples"]), _f(mg["margin_s"], "g")
            elif mg["found"]:
                ms, mt = "unstable at 0", "-"
            else:
                ms, mt = f"none <= {mg['max_delay']}", "-"
            chk = mg.get("check")
            if chk:
                c0, c1 = chk["at_margin"], chk["beyond"]
                cs = (f"d={c0['delay_samples']}: {c0['verdict']} ({_f(c0['growth_per_sample'], '.4g')} vs "
                      f"{_f(c0['log_rho'], '.4g')}); d={c1['delay_samples']}: {c1['verdict']} "
                      f"({_f(c1['growth_per_sample'], '.4g')} vs {_f(c1['log_rho'], '.4g')}); "
                      f"{'the margin separates them' if chk['separates'] else 'the margin does NOT separate them'}"
                      f" ({c0['steps']} samples per run")
                if not (c0["resolvable"] and c1["resolvable"]):
                    cs += "; the frozen-time rates predict less than e^2 growth or decay over the run"
                cs += ")"
            else:
                cs = "no margin to check" if "check" in mg else "-"
            L.append(f"{mg['law']:<20} {ms:>16} {mt:>10} {_f(mg['rho_at_margin'], '.6f'):>12} "
                     f"{_f(mg['rho_at_next'], '.6f'):>10}  {cs}")
            L.append(f"{'':<20} {mg['reason']}")
    if "sensitivity" in a:
        s = a["sensitivity"]
        L += ["", f"== Perturbation-direction sensitivity: P_T^form, push of {_f(s['speed_mps'], 'g')} m/s over steps "
              f"{s['window'][0]}..{s['window'][1]} (engine {s['engine']}) =="]
        if s.get("note"):
            L.append(f"note: {s['note']}")
        L.append(f"{'robot':>5} {'type':>8} {'dir':>4} {'coupled':>12} {'k = 0':>12} {'ratio':>8}")
        for r in s["rows"]:
            L.append(f"{r['robot']:>5} {r['type']:>8} {r['direction']:>4} {_f(r['p_form_coupled'], '12.6f'):>12} "
                     f"{_f(r['p_form_uncoupled'], '12.6f'):>12} {_f(r['ratio'], '8.4f'):>8}")
    return "\n".join(L)
