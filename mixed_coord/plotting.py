"""Every figure of the project (the only module that imports matplotlib).

Functions take Results or plain arrays and write PNG (and SVG) files; they
never compute physics. Matplotlib is imported lazily and always with the Agg
backend when no display is wanted.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save(fig, out, formats=("png", "svg")) -> list[Path]:
    """Save ``fig`` as ``out`` (with its suffix) or as out.<fmt> for each format; close it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = [out] if out.suffix else [out.with_suffix("." + f) for f in formats]
    for p in paths:
        fig.savefig(p, dpi=130, bbox_inches="tight")
    _plt().close(fig)
    return paths


def _types(result):
    return result.meta.get("types") or ["robot"] * result.m


def _windows(result):
    out = []
    for p in result.meta.get("scenario", {}).get("perturbations", []) or []:
        out.append((int(p["robot"]) - 1, int(p["start_step"]), int(p["stop_step"])))
    return out


def draw_trajectories(ax, result, title=None, legend=True):
    """x-y trajectories (solid), references (dashed), perturbation windows (thick) of one Result."""
    q, qr = result.q, result.q_ref
    types = _types(result)
    for i in range(result.m):
        c = COLORS[i % len(COLORS)]
        ax.plot(qr[:, i, 0], qr[:, i, 1], "--", color=c, lw=0.8, alpha=0.7)
        ax.plot(q[:, i, 0], q[:, i, 1], "-", color=c, lw=1.2, label=f"robot {i + 1} ({types[i]})")
        ax.plot(q[0, i, 0], q[0, i, 1], "o", color=c, ms=4)
    for n, (i, a, z) in enumerate(_windows(result)):
        z = min(z, q.shape[0] - 1)
        if a < z:
            ax.plot(
                q[a : z + 1, i, 0],
                q[a : z + 1, i, 1],
                "-",
                color="k",
                lw=3,
                alpha=0.45,
                label="perturbation (drive-away)" if n == 0 else None,
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=7, loc="best")


def plot_result(result, out=None, title=None):
    """Trajectories, position errors and pair distance errors of one run."""
    from .core.metrics import pair_distance_errors, pair_indices, position_errors

    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(16, 4.8))
    draw_trajectories(axs[0], result, title or "trajectories (references dashed)")
    pe = position_errors(result.q, result.q_ref)
    for i in range(result.m):
        axs[1].plot(result.t, pe[:, i], color=COLORS[i % len(COLORS)], lw=1, label=f"robot {i + 1}")
    _shade(axs[1], result)
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylabel("position error (m)")
    axs[1].set_title("tracking errors")
    axs[1].legend(fontsize=7)
    d = pair_distance_errors(result.q, result.q_ref)
    for n, (i, j) in enumerate(pair_indices(result.m)):
        axs[2].plot(result.t, d[:, n], lw=1, label=f"δ{i + 1}{j + 1}")
    _shade(axs[2], result)
    axs[2].set_xlabel("t (s)")
    axs[2].set_ylabel("pair distance error δ_ij (m)")
    axs[2].set_title("formation keeping")
    axs[2].legend(fontsize=7, ncol=2)
    for ax in axs[1:]:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return save(fig, out) if out else fig


def _shade(ax, result):
    ts = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 1.0
    for n, (_, a, z) in enumerate(_windows(result)):
        ax.axvspan(a * ts, z * ts, color="k", alpha=0.08, label="perturbation" if n == 0 else None)


def plot_trajectory_pair(left, right, titles, out, suptitle=None):
    """Two runs side by side (the paper's Fig. 3: without sharing / fully coupled)."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(13, 5.2))
    draw_trajectories(axs[0], left, titles[0])
    draw_trajectories(axs[1], right, titles[1], legend=False)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save(fig, out)


def heatmaps(
    tables,
    row_labels,
    col_labels,
    titles,
    out,
    suptitle=None,
    cmap="viridis_r",
    fmt="{:.3f}",
    diverging=False,
    cbar_label="P_T^form (m)",
):
    """Annotated heatmaps, one panel per table (rows: robot types, columns: topologies)."""
    plt = _plt()
    n = len(tables)
    fig, axs = plt.subplots(1, n, figsize=(6.2 * n, 4.8), squeeze=False)
    allv = np.concatenate([np.ravel(t) for t in tables])
    if diverging:
        lim = float(np.nanmax(np.abs(allv))) or 1.0
        vmin, vmax, cmap = -lim, lim, "RdBu_r"
    else:
        vmin, vmax = float(np.nanmin(allv)), float(np.nanmax(allv))
    for ax, tab, title in zip(axs[0], tables, titles):
        tab = np.asarray(tab, float)
        im = ax.imshow(tab, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
        ax.set_xticks(range(len(col_labels)), col_labels, rotation=35, ha="right", fontsize=8)
        ax.set_yticks(range(len(row_labels)), row_labels, fontsize=8)
        ax.set_title(title)
        span = vmax - vmin or 1.0
        for r in range(tab.shape[0]):
            for c in range(tab.shape[1]):
                v = tab[r, c]
                shade = abs(v) / span if diverging else (v - vmin) / span
                ax.text(
                    c,
                    r,
                    fmt.format(v),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if (shade > 0.6 if diverging else shade > 0.55) else "black",
                )
        fig.colorbar(im, ax=ax, shrink=0.85, label=cbar_label)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save(fig, out)


def slices(series, col_labels, titles, out, suptitle=None, ylabel="P_T^form (m)"):
    """Bar charts of P_T^form over topologies for a few robot-type groups (the paper's Fig. 5 and 6).

    ``series``: list (one per panel) of dicts label -> values over ``col_labels``.
    """
    plt = _plt()
    n = len(series)
    fig, axs = plt.subplots(1, n, figsize=(6.2 * n, 4.2), squeeze=False)
    for ax, ser, title in zip(axs[0], series, titles):
        k = len(ser)
        w = 0.8 / max(k, 1)
        x = np.arange(len(col_labels))
        for j, (lab, vals) in enumerate(ser.items()):
            ax.bar(x + (j - (k - 1) / 2) * w, vals, w, label=lab)
        ax.set_xticks(x, col_labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save(fig, out)


def time_series(result, out, title=None):
    """Pair distance errors δ_ij(t) and V(t) = Σ e_iᵀ e_i of one run."""
    from .core.metrics import lyapunov, pair_distance_errors, pair_indices

    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(10, 6.4), sharex=True)
    d = pair_distance_errors(result.q, result.q_ref)
    for n, (i, j) in enumerate(pair_indices(result.m)):
        axs[0].plot(result.t, d[:, n], lw=1, label=f"δ{i + 1}{j + 1}")
    axs[0].set_ylabel("δ_ij (m)")
    axs[0].legend(fontsize=7, ncol=3)
    axs[1].semilogy(result.t, np.maximum(lyapunov(result.e), 1e-16), color="k", lw=1)
    axs[1].set_ylabel("V(t) = Σ e_iᵀ e_i")
    axs[1].set_xlabel("t (s)")
    for ax in axs:
        _shade(ax, result)
        ax.grid(True, alpha=0.3)
    if title:
        axs[0].set_title(title)
    fig.tight_layout()
    return save(fig, out)


def line_panels(
    panels, x, titles, out, xlabel, ylabel="P_T^form (m)", suptitle=None, logx=False, logy=False, xticks=None
):
    """One panel per entry of ``panels`` (dicts label -> y over ``x``), lines with markers; NaN/inf gaps."""
    plt = _plt()
    n = len(panels)
    fig, axs = plt.subplots(1, n, figsize=(5.8 * n, 4.2), squeeze=False, sharey=True)
    xs = np.asarray(x, float)
    for ax, ser, title in zip(axs[0], panels, titles):
        for lab, ys in ser.items():
            ys = np.asarray(ys, float)
            ax.plot(xs, np.where(np.isfinite(ys), ys, np.nan), marker="o", ms=4, lw=1.2, label=lab)
        if logx:
            ax.set_xscale("symlog", linthresh=float(min(v for v in xs if v > 0)) if (xs > 0).any() else 1.0)
        if logy:
            ax.set_yscale("log")
        if xticks is not None:
            ax.set_xticks(xs, xticks)
        ax.set_xlabel(xlabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axs[0][0].set_ylabel(ylabel)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save(fig, out)


def animate(result, out, fps: int = 25, speed: float = 4.0, progress=None, dpi: int = 90):
    """Animate a run: robot glyphs with heading and type, references, communication links, time.

    Parameters
    ----------
    result : Result
    out : path ending in .gif or .mp4
    fps : int
        Frames per second of the file.
    speed : float
        Simulated seconds per second of video.
    progress : callable(done, total), optional
    """
    plt = _plt()
    from matplotlib import animation
    from matplotlib.patches import Circle, Polygon

    out = Path(out)
    ts = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.01
    stride = max(1, int(round(speed / (fps * ts))))
    frames = list(range(0, result.q.shape[0], stride))
    q, qr = result.q, result.q_ref
    types = _types(result)
    from .core.models import MODELS

    holonomic = [MODELS.get(t).holonomic if t in MODELS else True for t in types]
    links = sorted({(min(int(a), int(b)), max(int(a), int(b))) for a, b in np.asarray(result.links).reshape(-1, 2)})
    fig, ax = plt.subplots(figsize=(7, 5))
    allxy = np.concatenate([q[..., :2].reshape(-1, 2), qr[..., :2].reshape(-1, 2)])
    allxy = allxy[np.all(np.isfinite(allxy), axis=1)]
    lo, hi = allxy.min(0) - 0.4, allxy.max(0) + 0.4
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for i in range(result.m):
        ax.plot(qr[:, i, 0], qr[:, i, 1], "--", color=COLORS[i % len(COLORS)], lw=0.6, alpha=0.5)
    link_lines = [ax.plot([], [], "-", color="0.6", lw=0.8, zorder=1)[0] for _ in links]
    trails = [ax.plot([], [], "-", color=COLORS[i % len(COLORS)], lw=1.2)[0] for i in range(result.m)]
    refs = [ax.plot([], [], "x", color=COLORS[i % len(COLORS)], ms=6)[0] for i in range(result.m)]
    size = 0.08
    glyphs = []
    for i in range(result.m):
        c = COLORS[i % len(COLORS)]
        if not holonomic[i]:
            g = Polygon(np.zeros((3, 2)), closed=True, color=c, zorder=3)
        else:
            g = Circle((0, 0), size * 0.8, color=c, zorder=3)
        ax.add_patch(g)
        glyphs.append(g)
    heads = [ax.plot([], [], "-", color="k", lw=1.2, zorder=4)[0] for _ in range(result.m)]
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top")
    ax.set_title(
        "mixed fleet: ▲ non-holonomic (unicycle, car-like), ● holonomic (omni, mecanum); x reference; grey: links"
    )

    def draw(n):
        k = frames[n]
        for li, (a, b) in enumerate(links):
            link_lines[li].set_data([q[k, a, 0], q[k, b, 0]], [q[k, a, 1], q[k, b, 1]])
        for i in range(result.m):
            x, y, th = q[k, i]
            k0 = max(0, k - int(10 / ts))
            trails[i].set_data(q[k0 : k + 1, i, 0], q[k0 : k + 1, i, 1])
            refs[i].set_data([qr[k, i, 0]], [qr[k, i, 1]])
            c, s = np.cos(th), np.sin(th)
            if not holonomic[i]:
                pts = np.array([[1.4 * size, 0], [-size, 0.7 * size], [-size, -0.7 * size]])
                glyphs[i].set_xy(pts @ np.array([[c, s], [-s, c]]) + [x, y])
            else:
                glyphs[i].center = (x, y)
            heads[i].set_data([x, x + 1.6 * size * c], [y, y + 1.6 * size * s])
        clock.set_text(f"t = {result.t[k]:6.2f} s")
        if progress:
            progress(n + 1, len(frames))
        return [*link_lines, *trails, *refs, *glyphs, *heads, clock]

    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        import matplotlib as mpl

        try:
            import imageio_ffmpeg
        except ImportError as exc:
            raise RuntimeError(
                "MP4 output needs the optional 'video' extra (imageio-ffmpeg); "
                "write a .gif instead or install mixed_coord[video]"
            ) from exc
        mpl.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer = animation.FFMpegWriter(fps=fps)
    anim.save(str(out), writer=writer, dpi=dpi)
    plt.close(fig)
    return out


def analysis_figures(a: dict, out) -> list:
    """Figures of a ``mixed-coord analyze`` mapping: V(t) and φ(t) of the theorem runs, frozen-time ρ(t).

    Parameters
    ----------
    a : dict
        :func:`mixed_coord.analysis.analyze.analyze`'s result (its ``_series`` holds the time series).
    out : path
        Folder; files ``analysis_energy`` and ``analysis_rho`` (PNG and SVG).

    Returns
    -------
    list of Path
    """
    from pathlib import Path

    plt = _plt()
    out = Path(out)
    files = []
    series = a.get("_series")
    if series:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for key, label in (("theorem1", "no delay"), ("theorem2", "uniform delay")):
            s = series[key]
            axes[0].semilogy(s["t"], s["V"][: len(s["t"])], label=label)
            axes[1].plot(s["t"], s["phi"], label=label)
        axes[0].set_ylabel("V(t) = Σ eᵀe")
        axes[1].set_ylabel("φ(t) = −Σ eᵀc")
        axes[1].set_xlabel("t (s)")
        for ax in axes:
            ax.legend()
            ax.grid(alpha=0.3)
        files += save(fig, out / "analysis_energy")
        plt.close(fig)
    lin = a.get("linear")
    if lin:
        fig, ax = plt.subplots(figsize=(9, 3.5))
        ax.plot(lin["t_s"], lin["rho"], ".-")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("frozen-time ρ")
        ax.grid(alpha=0.3)
        files += save(fig, out / "analysis_rho")
        plt.close(fig)
    return files


def scene_figure(markers, out=None, title=None, ax=None):
    """A top view (x-y, ``map``) of the fleet's markers: what RViz or Foxglove show of one sample.

    ``markers`` are :class:`mixed_coord.core.markers.Marker` plain data, e.g. a bag's ``/markers`` array
    (:func:`mixed_coord.bag.convert.bag_markers`): glyphs (arrow, disc, box) with their heading lines,
    translucent reference arrows, trails, the error texts and the link arrows coloured by state. Draws into
    ``ax`` (returns it) or a new figure saved to ``out`` (returns the paths).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, FancyArrow, Patch, Rectangle

    from .core import markers as mk

    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.5, 6.5))
    xs, ys = [], []
    for x in markers:
        if x.type == mk.ARROW:
            length, width = x.scale[0], x.scale[1]
            ax.add_patch(
                FancyArrow(
                    x.x,
                    x.y,
                    length * np.cos(x.theta),
                    length * np.sin(x.theta),
                    width=0.45 * width,
                    head_width=width,
                    head_length=0.4 * length,
                    length_includes_head=True,
                    color=x.color,
                    zorder=3 if x.ns == mk.NS_ROBOTS else 2,
                    lw=0,
                )
            )
            xs.append(x.x)
            ys.append(x.y)
        elif x.type == mk.CYLINDER:
            ax.add_patch(Circle((x.x, x.y), 0.5 * x.scale[0], color=x.color, zorder=3, lw=0))
            xs.append(x.x)
            ys.append(x.y)
        elif x.type == mk.CUBE:
            c, s = np.cos(x.theta), np.sin(x.theta)
            hl, hw = 0.5 * x.scale[0], 0.5 * x.scale[1]
            corner = (x.x - c * hl + s * hw, x.y - s * hl - c * hw)
            ax.add_patch(
                Rectangle(corner, x.scale[0], x.scale[1], angle=np.degrees(x.theta), color=x.color, zorder=3, lw=0)
            )
            xs.append(x.x)
            ys.append(x.y)
        elif x.type == mk.LINE_STRIP and x.points:
            p = np.asarray(x.points)
            ax.plot(p[:, 0], p[:, 1], "-", color=x.color[:3], alpha=x.color[3], lw=1.2, zorder=1)
        elif x.type == mk.LINE_LIST and x.points:
            p = np.asarray(x.points)[:, :2]
            cols = x.colors[::2] if x.colors else [x.color] * (len(p) // 2)
            lw = 1.6 if x.ns == mk.NS_LINKS else 1.4
            ax.add_collection(
                LineCollection(
                    p.reshape(-1, 2, 2), colors=cols, linewidths=lw, zorder=4 if x.ns == mk.NS_HEADINGS else 2
                )
            )
        elif x.type == mk.TEXT_VIEW_FACING:  # above the robot, as a 3D view shows it; on two lines here
            text = " ".join(x.text.split()).replace(", ", "\n")
            ax.annotate(
                text,
                (x.x, x.y),
                xytext=(0, 14),
                textcoords="offset points",
                fontsize=6.5,
                ha="center",
                va="bottom",
                color=tuple(0.6 * v for v in x.color[:3]),
                zorder=5,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.75},
            )
    if xs:
        pad = 0.4
        ax.set_xlim(min(xs) - pad, max(xs) + pad)
        ax.set_ylim(min(ys) - pad, max(ys) + pad + 0.15)  # room for the texts above the robots
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m), frame map")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    handles = [
        Line2D([], [], color=c[:3], lw=2, label=f"link {name}") for name, c in zip(mk.LINK_STATES, mk.LINK_COLOURS)
    ]
    handles += [
        Patch(color=(0.5, 0.5, 0.5, 0.35), label="reference (translucent arrow)"),
        Line2D([], [], color="0.4", lw=1.2, label=f"trail ({mk.TRAIL_S:g} s)"),
    ]
    ax.legend(handles=handles, fontsize=7, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    if fig is None:
        return ax
    return save(fig, out) if out is not None else fig
