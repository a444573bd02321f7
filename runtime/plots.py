"""Drawing for people: a run's formation, error bars, conjugate points, striction, DMD velocities.

Only NumPy arrays in, PNG files out, through matplotlib's object API
(``Figure`` with its own Agg canvas): no pyplot state, no global backend
switch, safe in threads and in a user's own matplotlib session.

Every figure is drawn at its printed size, PRINT_WIDTH wide (a two-column paper's text width), with its
text at TICK_PT to TITLE_PT, and saved at DPI; :func:`save` sets those sizes on every axes, and
tests/test_figures.py checks each figure at that size (no text under 6 pt, none crowding another or
leaving the canvas, axes filling the canvas).
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # matplotlib loads with the first figure: a run whose figure a drawer process draws needs none
    from matplotlib.figure import Figure

PRINT_WIDTH = 7.2  # inches: the full text width of a two-column page
DPI = 200  # 1440 px across
TICK_PT, LABEL_PT, TITLE_PT = 7.0, 8.0, 8.0  # tick labels and legends; axis labels; panel titles
SUPTITLE_PT = 9.0
# Each predictor (or estimator) a line style and a marker, the markers of one offset from the next's: where curves
# coincide (as online DMD's do with the ideal velocity) each still shows.
STYLES = [("-", "o"), ("--", "x"), ("-.", "s"), (":", "^")]
MARK_EVERY = 12


def run_title(config: dict[str, Any], extra: str = "") -> str:
    """The title of a run's figure from its summary's ``config`` block: the folder, the potential and its
    parameter values, then the lattice (N, side, d, t_s, T, head), the position noise when there is any, and
    ``extra``."""
    values = ", ".join(f"{n} = {v:g}" for n, v in zip(config.get("param_names", []), config["params"], strict=False))
    head = ", ".join(f"{v:.3g}" for v in config["head"])
    noise = f", σ = {config['noise_pos']:g}" if config.get("noise_pos") else ""
    return (
        f"{config['folder']}: {config['potential']}" + (f", {values}" if values else "") + "\n"
        f"N = {config['followers']} followers ({config['side']}), d = {config['d']:g}, t_s = {config['ts']:g}, "
        f"T = {config['T']:g}, head [{head}]{noise}" + (f"\n{extra}" if extra else "")
    )


def print_figure(height: float, constrained: bool = True) -> Figure:
    """A Figure PRINT_WIDTH × ``height`` inches at DPI, laid out by matplotlib's constrained layout unless
    ``constrained`` is false (the caller then places the axes itself, which is cheaper)."""
    from matplotlib.figure import Figure

    return Figure(figsize=(PRINT_WIDTH, height), dpi=DPI, layout="constrained" if constrained else None)


def save(fig: Figure, path: Path) -> Figure:
    """Set the print sizes of every axes' ticks, labels and title (a title drawn smaller keeps its size),
    write ``path`` at the figure's own size and DPI, and return the figure."""
    for ax in fig.get_axes():
        ax.tick_params(which="both", labelsize=TICK_PT)
        for axis in (ax.xaxis, ax.yaxis):
            axis.label.set_fontsize(LABEL_PT)
            axis.get_offset_text().set_fontsize(TICK_PT)
        for title in (ax.title, getattr(ax, "_left_title"), getattr(ax, "_right_title")):  # noqa: B009 (no public Text)
            title.set_fontsize(min(TITLE_PT, title.get_fontsize()))
    raw = io.BytesIO()
    fig.savefig(raw, format="rgba")  # the very pixels savefig would write as PNG, laid out the same way
    width, height = int(fig.bbox.width), int(fig.bbox.height)
    write_png(path, np.frombuffer(raw.getbuffer(), np.uint8).reshape(height, width, 4), fig.dpi)
    return fig


def write_png(path: Path, rgba: np.ndarray, dpi: float) -> None:
    """Write an [h, w, 4] uint8 image as PNG, as RGB when it is opaque, unfiltered rows at zlib level 1:
    the same pixels as matplotlib's PNG, written in a fifth of the time (its encoder filters every row and
    compresses at level 6, which took longer than the run it draws), the file about as large."""
    import matplotlib

    opaque = bool((rgba[..., 3] == 255).all())
    pixels = rgba[..., :3] if opaque else rgba
    rows = np.zeros((pixels.shape[0], pixels.shape[1] * pixels.shape[2] + 1), np.uint8)  # filter byte 0: none
    rows[:, 1:] = pixels.reshape(pixels.shape[0], -1)
    ppm = int(dpi / 0.0254 + 0.5)
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/".encode("latin-1")
    chunks = [
        (b"IHDR", struct.pack(">IIBBBBB", pixels.shape[1], pixels.shape[0], 8, 2 if opaque else 6, 0, 0, 0)),
        (b"tEXt", b"Software\0" + software),
        (b"pHYs", struct.pack(">IIB", ppm, ppm, 1)),
        (b"IDAT", zlib.compress(rows.data, 1)),
        (b"IEND", b""),
    ]
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        for kind, data in chunks:
            f.write(struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data)))


def legend_below(fig: Figure, axes: Any, ncol: int, **kw: Any) -> None:
    """One legend under the figure for the labelled artists of ``axes`` (a label once), outside the panels."""
    handles: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=ncol, fontsize=TICK_PT, **kw)


def _formation_axes(ax: Any, arrays: dict[str, np.ndarray], every: int | None = None, cbar: bool = True) -> Any:
    from matplotlib.collections import LineCollection

    x, K = arrays["x"], arrays["K"]
    T = x.shape[0]
    every = every or max(1, T // 10)
    lim = max(np.nanmax(np.abs(K)), 1e-12)
    ax.add_collection(LineCollection(list(x[::every]), colors="0.75", linewidths=0.6, zorder=1))
    tracks = np.unique(np.linspace(1, x.shape[1] - 1, 5).astype(int))
    for k, i in enumerate(tracks):
        ax.plot(
            x[:, i, 0],
            x[:, i, 1],
            color="tab:green",
            lw=0.8,
            alpha=0.7,
            zorder=1,
            label="follower trajectories (integral curves of S)" if k == 0 else None,
        )
    sc = ax.scatter(
        x[::every, 1:, 0],
        x[::every, 1:, 1],
        c=K[::every, 1:],
        cmap="coolwarm",
        vmin=-lim,
        vmax=lim,
        s=3,
        zorder=2,
        label="followers (colour: exact K)",
    )
    ax.plot(x[:, 0, 0], x[:, 0, 1], "k-", lw=1.6, zorder=3, label="head geodesic h(t)")
    ax.plot(x[0, 0, 0], x[0, 0, 1], "ko", ms=4, zorder=4)
    ax.set_xlabel("x₁ (chart units)")
    ax.set_ylabel("x₂ (chart units)")
    ax.set_aspect("equal", adjustable="datalim")
    if cbar:
        cb = ax.figure.colorbar(sc, ax=ax, label="Gaussian curvature K", shrink=0.9)
        cb.ax.yaxis.label.set_fontsize(LABEL_PT)
    return sc


# Who draws formation_figure's figure instead of this process: (arrays, path, title) -> drawn (formation_drawn_by).
FormationDrawer = Callable[[dict[str, np.ndarray], Path, str], bool]
_FORMATION_DRAWER: ContextVar[FormationDrawer | None] = ContextVar("formation_drawer", default=None)


@contextmanager
def formation_drawn_by(draw: FormationDrawer) -> Iterator[None]:
    """Within the block, :func:`formation_figure` hands its figure to ``draw(arrays, path, title)`` (the CLI's
    drawer process, which imports matplotlib while the run computes); when ``draw`` returns False the figure
    is drawn here after all, so the file is the same either way."""
    token = _FORMATION_DRAWER.set(draw)
    try:
        yield
    finally:
        _FORMATION_DRAWER.reset(token)


def formation_figure(arrays: dict[str, np.ndarray], path: Path, title: str = "") -> Figure | None:
    """Chart view of the lattice: head path, orthogonal geodesics every ~T/10, followers coloured by K; the
    Figure, or None when the drawer of :func:`formation_drawn_by` wrote ``path``.

    Drawn on every ``simulate``, so it is kept cheap: fixed margins and legend place (``tight_layout`` and
    ``loc="best"`` measure every artist, which cost more than the run itself).
    """
    draw = _FORMATION_DRAWER.get()
    if draw is not None and draw(arrays, path, title):
        return None
    fig = print_figure(5.6, constrained=False)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.09, top=0.9)
    ax = fig.subplots()
    _formation_axes(ax, arrays)
    ax.set_title(title or "swarm formation", fontsize=TITLE_PT)
    ax.legend(loc="upper left", fontsize=TICK_PT, framealpha=0.8)
    return save(fig, path)


ERROR_GROUPS = {"ts": "communication period t_s (time units)", "d": "inter-agent distance d (chart units)"}


def error_bars(
    rows: list[dict[str, Any]], path: Path, group: str, title: str, panel_titles: dict[str, str] | None = None
) -> Figure:
    """Figs. 3–4: median percentage error with p90 whiskers and mean marker, per potential (a row each, titled
    by ``panel_titles``) and estimator; the x axis gives ``group``'s value under each bar group and the
    potential's a under each block of them."""
    potentials = sorted({r["potential"] for r in rows})
    estimators = ["metric", "metric4", "chart"]
    groups = sorted({(r["a"], r[group]) for r in rows})
    fig = print_figure(2.5 * len(potentials) + 0.9)
    axes = fig.subplots(len(potentials), 1, sharex=True, squeeze=False)[:, 0]
    width = 0.8 / len(estimators)
    pos0 = np.arange(len(groups))
    blocks = {a: [k for k, g in enumerate(groups) if g[0] == a] for a in dict.fromkeys(g[0] for g in groups)}
    for ax, pot in zip(axes, potentials, strict=True):
        for k, est in enumerate(estimators):
            sel = [
                next(
                    (r for r in rows if r["potential"] == pot and (r["a"], r[group]) == g and r["estimator"] == est),
                    None,
                )
                for g in groups
            ]
            pos = pos0 + (k - 1) * width
            med = [r["median_pct"] if r and r["median_pct"] is not None else np.nan for r in sel]
            p90 = [r["p90_pct"] if r and r["p90_pct"] is not None else np.nan for r in sel]
            mean = [r["mean_pct"] if r and r["mean_pct"] is not None else np.nan for r in sel]
            ax.bar(pos, med, width, label=f"{est} (bar: median)", alpha=0.8)
            ax.errorbar(pos, med, yerr=[np.zeros(len(med)), np.subtract(p90, med)], fmt="none", ecolor="k", lw=0.6)
            ax.plot(pos, mean, "ks", ms=2, label="mean" if k == 0 else None)
        for ks in list(blocks.values())[1:]:
            ax.axvline(ks[0] - 0.5, color="0.6", lw=0.6)
        ax.set_yscale("log")
        ax.set_ylabel("curvature error (%)")
        ax.set_title((panel_titles or {}).get(pot, pot), loc="left")
        ax.grid(axis="y", alpha=0.3)
    long = ERROR_GROUPS.get(group, group)
    bottom = axes[-1]
    bottom.set_xticks(pos0, [f"{v:g}" for _a, v in groups], minor=True)
    bottom.set_xticks([float(np.mean(ks)) for ks in blocks.values()], [f"a = {a:g}" for a in blocks])
    for ax in axes:
        ax.tick_params(axis="x", which="major", length=0, pad=16)
    bottom.xaxis.remove_overlapping_locs = False  # a block's middle value sits under its "a = …" label
    bottom.set_xlim(-0.5, len(groups) - 0.5)
    bottom.set_xlabel(f"{long}, grouped by the potential's a")
    legend_below(fig, axes[:1], ncol=4, title="whisker: p90 (log scale)", title_fontsize=TICK_PT)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)


def _root_points(arrays: dict[str, np.ndarray], roots: dict[str, list[float]], d: float) -> np.ndarray:
    """Chart positions of the zeros of J, interpolated between the bracketing agents."""
    pts = []
    for j, ss in roots.items():
        for s in ss:
            i, frac = int(s // d), (s % d) / d
            x = arrays["x"][int(j)]
            pts.append(x[i] + frac * (x[min(i + 1, x.shape[0] - 1)] - x[i]))
    return np.array(pts).reshape(-1, 2)


def conjugate_figure(result: dict[str, Any], d: float, path: Path, title: str) -> Figure:
    """Formation with the zeros of J marked and an enlargement around the first one (top), J(s) per geodesic
    (bottom)."""
    from matplotlib.patches import Rectangle

    arrays, roots = result["arrays"], result["roots"]
    pts = _root_points(arrays, roots, d)
    fig = print_figure(7.4)
    ax, ins, axj = fig.subplot_mosaic([["f", "i"], ["j", "j"]], height_ratios=[1.5, 1]).values()
    _formation_axes(ax, arrays)
    _formation_axes(ins, arrays, every=1, cbar=False)
    if len(pts):
        for a_ in (ax, ins):
            a_.plot(
                pts[:, 0], pts[:, 1], "x", color="magenta", ms=5, mew=1.5, label="conjugate point (J = 0)", zorder=5
            )
        c, r = pts.mean(axis=0), max(0.5, float(np.ptp(pts, axis=0).max()) * 0.75)
        ins.set_xlim(c[0] - r, c[0] + r)
        ins.set_ylim(c[1] - r, c[1] + r)
        ins.set_aspect("equal", adjustable="box")
        ax.add_patch(Rectangle((c[0] - r, c[1] - r), 2 * r, 2 * r, fill=False, ec="magenta", lw=1.2))
    ins.set_title("enlargement of the magenta box\n(every communication time)")
    ax.set_title("the formation")
    s = np.arange(arrays["J"].shape[1]) * d
    for j in roots:
        axj.plot(s, arrays["J"][int(j)], lw=0.8)
    if not roots:
        axj.plot(s, arrays["J"][0], lw=0.8)
    axj.axhline(0, color="k", lw=0.8)
    axj.set_xlabel("arclength s along the orthogonal geodesic (chart units)")
    axj.set_ylabel("Jacobi field J(s) = g(J, e)")
    axj.set_title("J along the geodesics that reach a zero")
    axj.grid(alpha=0.3)
    legend_below(fig, [ax], ncol=2)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)


def striction_figure(arrays: dict[str, np.ndarray], agent: int, names: list[str], path: Path, title: str) -> Figure:
    """Left: the formation; right: estimates of follower ``agent`` over time against the exact K."""
    fig = print_figure(4.3)
    ax, axk = fig.subplots(1, 2)
    _formation_axes(ax, arrays)
    ax.plot(arrays["x"][:, agent, 0], arrays["x"][:, agent, 1], color="orange", lw=1.6, label=f"follower {agent}")
    t = arrays["t"]
    axk.plot(t, arrays["K"][:, agent], "k-", lw=3, alpha=0.4, label="exact K (generated code)")
    styles = {"jacobi": ("--", "o"), "metric": (":", "x"), "ambient": ("-.", "s"), "chart_vector": ("-", "^")}
    step = max(1, len(t) // MARK_EVERY)
    for k, n in enumerate(names):
        ls, marker = styles.get(n, ("-", "v"))
        y = arrays[f"kappa_{n}"][:, agent]
        axk.plot(
            t,
            y,
            ls,
            marker=marker,
            markevery=(k * step // len(names), step),
            ms=3.5,
            mfc="none",
            lw=1.1,
            label=f"κ {n}",
        )
    axk.set_xlabel("time t (time units)")
    axk.set_ylabel(f"curvature at follower {agent}")
    axk.set_title("chart_vector reads 0 on the striction curve;\nmetric-based estimators track K")
    axk.grid(alpha=0.3)
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    engine = fig.get_layout_engine()
    if isinstance(engine, ConstrainedLayoutEngine):
        engine.set(wspace=0.08)  # the colour bar's label clear of the next panel's
    legend_below(fig, [ax, axk], ncol=3)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)


def velocity_panel(
    axes: Any, t: np.ndarray, ideal: np.ndarray, series: dict[str, np.ndarray], label_prefix: str = ""
) -> None:
    """Two stacked axes (v₁, v₂) of a follower's chart velocity: ideal lattice (a wide grey band under the
    rest) vs predictions (drawn over it, each with its own line style and markers)."""
    step = max(1, len(t) // MARK_EVERY)
    for c, ax in enumerate(axes):
        ax.plot(t, ideal[:, c], "-", color="0.55", lw=4, alpha=0.45, zorder=1, label="ideal lattice velocity")
        for k, (name, y) in enumerate(series.items()):
            ls, marker = STYLES[k % len(STYLES)]
            ax.plot(
                t,
                y[:, c],
                linestyle=ls,
                marker=marker,
                markevery=(k * step // max(1, len(series)), step),
                ms=3.5,
                mfc="none",
                lw=1.0,
                color=f"C{k}",
                zorder=3 + k,
                label=f"{label_prefix}{name}",
            )
        ax.set_ylabel(f"v{'₁₂'[c]} (chart units per time unit)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t (time units)")


def velocity_figure(t: np.ndarray, ideal: np.ndarray, series: dict[str, np.ndarray], path: Path, title: str) -> Figure:
    """Velocity of the first follower: ideal vs each predictor (one-step predictions)."""
    fig = print_figure(5.0)
    axes = fig.subplots(2, 1, sharex=True)
    velocity_panel(axes, t, ideal, series)
    legend_below(fig, axes[:1], ncol=len(series) + 1)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)


def dmd_figure(panels: list[Any], path: Path, title: str) -> Figure:
    """Fig. 7: one column per head IC, rows v₁ and v₂: ideal vs DMD with original and approximate data."""
    fig = print_figure(5.2)
    axes = fig.subplots(2, len(panels), sharex=True, squeeze=False)
    for col, (label, t, ideal, series) in enumerate(panels):
        velocity_panel(axes[:, col], t, ideal, series)
        axes[0, col].set_title(f"head {label}")
    legend_below(fig, axes[:1, 0], ncol=3)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)
