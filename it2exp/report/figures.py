"""Figures: Fig. 1 (backlash loop) and Figs. 6-14 (outputs, errors, control signals per case).

Generic in m (one subplot per output/input); no plant-specific code. Names and units come
from the trace file's root attributes. Type-1 and type-2 are the paper comparison pair
(see `it2exp.report.PAIR`). Uses matplotlib's object API (no pyplot, no GUI backend).
Each figure is written as PNG and PDF, each atomically (temporary file + rename); the PDF
carries no creation date, so reruns on the same traces give the same files.

A stable cell (see `replicas`) is drawn as its lowest-seed ok run: its replicas agree to the
stable threshold, so a band would be invisible. An unclassified cell with several runs also
gets the range over its runs as a band. An erratic cell is drawn as the pointwise median
over its ok replicas with their pointwise p5-p95 band: one replica of such a loop is one
sample, and the median with its band is what any machine reproduces.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
from matplotlib.figure import Figure

import pandas as pd

from . import paper_values
from .cells import PAIR, SIDES, case_number
from .frame import case_names, cell_runs, channels, horizon, representative, traces_of
from .replicas import BAND, ERRATIC, STABLE

STYLE = {
    "reference": dict(color="black", linestyle="--", linewidth=1.2),
    "type-1": dict(color="tab:blue", linestyle="-.", linewidth=1.3),
    "type-2": dict(color="tab:red", linestyle="-", linewidth=1.3),
}
LABEL = {
    "type-1": "type-1 [24] (type1 + baseline)",
    "type-2": "type-2 IAIT2F (it2 + iait2f)",
}
KINDS = ("outputs", "errors", "control")
CAPTION = {
    "outputs": "Output trajectories ({syms}) tracking the reference signals",
    "errors": "Tracking errors ({syms})",
    "control": "Control signals ({syms})",
}
PNG_DPI = 150

# Fig. 1 input and parameters (Sec. 2, Remark 1)
FIG1 = dict(amplitude=6.5, omega=2.3, alpha=1.0, c=3.1635, b1=0.345, w0=0.0, t_end=10.0, dt=1e-3)


# --------------------------------------------------------------------------- saving
def save(fig: Figure, out_dir: Path, stem: str, files: dict) -> Dict[str, Path]:
    """The figure as `<stem>.png` and `<stem>.pdf` into `files` (path: bytes); the PDF
    without its creation date, so reruns on the same traces give the same bytes."""
    paths = {}
    for ext in ("png", "pdf"):
        buf = io.BytesIO()
        kwargs = {"metadata": {"CreationDate": None}} if ext == "pdf" else {"dpi": PNG_DPI}
        fig.savefig(buf, format=ext, **kwargs)
        paths[ext] = out_dir / f"{stem}.{ext}"
        files[paths[ext]] = buf.getvalue()
    return paths


def axis_label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def names(meta: dict, key: str, n: int, sym: str = "") -> List[str]:
    """The file's `key` list (output_names, input_units, ...) padded to n: `<sym><i>` for a
    missing name, "" for a missing unit (no `sym`)."""
    values = [str(v) for v in np.atleast_1d(meta.get(key, []))]
    return [values[i] if i < len(values) and values[i] else (f"{sym}{i + 1}" if sym else "") for i in range(n)]


def finite(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


# --------------------------------------------------------------------------- Fig. 1
def _default_backlash() -> Optional[Callable]:
    try:
        from it2exp.hysteresis import backlash
    except ImportError:
        return None
    return backlash


def fig01_hysteresis(out_dir, files: dict, backlash_fn: Optional[Callable] = None) -> Optional[dict]:
    """Fig. 1: omega = P[v] against v for v = 6.5 sin 2.3t, alpha = 1, c = 3.1635, B1 = 0.345, omega(0) = 0.

    Returns None (and writes nothing) when no backlash operator is available.
    """
    fn = backlash_fn or _default_backlash()
    if fn is None:
        return None
    p = FIG1
    t = np.arange(0.0, p["t_end"] + p["dt"] / 2, p["dt"])
    v = p["amplitude"] * np.sin(p["omega"] * t)
    w = np.asarray(fn(v, p["alpha"], p["c"], p["b1"], w0=p["w0"]), dtype=float)
    fig = Figure(figsize=(5.0, 4.2))
    ax = fig.add_subplot()
    ax.plot(v, w, color="tab:red", linewidth=1.2, label=r"$\omega = P[v]$")
    ax.plot(v, p["c"] * v, color="grey", linestyle=":", linewidth=0.9, label=r"$c\,v$")
    ax.set_xlabel(r"$v$")
    ax.set_ylabel(r"$\omega$")
    ax.set_title(f"Fig. 1  Backlash-like hysteresis\n"
                 rf"$v = {p['amplitude']}\,\sin({p['omega']}t)$, $\alpha$ = {p['alpha']:g}, "
                 rf"$c$ = {p['c']:g}, $B_1$ = {p['b1']:g}, $\omega(0)$ = {p['w0']:g}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    paths = save(fig, Path(out_dir), "fig01_hysteresis", files)
    return {"number": 1, "title": "Fig. 1 - Backlash-like hysteresis", **paths}


# --------------------------------------------------------------------------- Figs. 6-14
def _series(run: dict, kind: str) -> np.ndarray:
    if kind == "outputs":
        return run["y"]
    if kind == "errors":
        return run["y"] - run["y_ref"]
    return run["u"]


def _side(frame: pd.DataFrame, rows: pd.DataFrame) -> dict:
    """What a figure draws of one cell: its ok runs' traces, its representative run, its names,
    units and horizon."""
    meta = frame.attrs["files"][rows["path"].iloc[0]]
    m = channels(frame, rows)
    ok = rows[rows["status"] == "ok"]
    rep = representative(rows)
    return {"m": m, "ok": traces_of(ok), "rep": traces_of(rep)[0], "rep_ok": bool((rep["status"] == "ok").all()),
            "diverged": len(rows) - len(ok), "horizon": horizon(frame, rows),
            "names": {"output": names(meta, "output_names", m, "y"), "input": names(meta, "input_names", m, "u")},
            "units": {"output": names(meta, "output_units", m), "input": names(meta, "input_units", m)}}


def _stack(side: dict, kind: str, i: int):
    """(t, runs x samples) of channel i over the ok runs, None for fewer than two or other grids."""
    runs = side["ok"]
    if len(runs) < 2 or any(r["t"].shape != runs[0]["t"].shape for r in runs):
        return None
    return runs[0]["t"], np.stack([finite(_series(r, kind)[:, i]) for r in runs])


def _envelope(side: dict, kind: str, i: int):
    """(t, min, max) pointwise over the ok runs, None for fewer than two, other grids or no spread."""
    t, stack = _stack(side, kind, i) or (None, None)
    if stack is None or np.isnan(stack).all():
        return None
    lo, hi = np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
    if not np.nanmax(hi - lo) > 0:  # identical runs: a band would add nothing but a legend entry
        return None
    return t, lo, hi


def _median_band(side: dict, kind: str, i: int):
    """(t, median, p5, p95) pointwise over the ok replicas, or None when fewer than two share a grid."""
    t, stack = _stack(side, kind, i) or (None, None)
    return None if stack is None else (t, np.nanmedian(stack, axis=0), *np.nanpercentile(stack, BAND, axis=0))


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "case"


def figure_numbers(case: Optional[int]):
    if case is None:
        return None
    if case in paper_values.FIGURES:
        return paper_values.FIGURES[case]
    first = 6 + 3 * (case - 1)
    return (first, first + 1, first + 2)


def _pair_figure(cells: Dict[str, dict], kind: str, case: Optional[int], title: str,
                 zoom_first_second: bool, classes: Dict[str, Optional[str]]) -> Figure:
    """m stacked panels over 0..horizon; with `zoom_first_second`, a side panel per row for t in [0, 1]."""
    ref_cell = cells.get("type-2") or cells.get("type-1")
    m = ref_cell["m"]
    io_kind = "input" if kind == "control" else "output"
    names, units = ref_cell["names"][io_kind], ref_cell["units"][io_kind]
    end = max(c["horizon"] for c in cells.values())
    zoom = zoom_first_second and kind == "control"
    fig = Figure(figsize=(9.5 if zoom else 7.5, 1.0 + 2.3 * m))
    grid = fig.add_gridspec(m, 2 if zoom else 1, width_ratios=[3.2, 1.0] if zoom else None)
    axes = [fig.add_subplot(grid[i, 0]) for i in range(m)]
    zooms = [fig.add_subplot(grid[i, 1]) for i in range(m)] if zoom else []
    for i, ax in enumerate(axes):
        targets = [ax] + ([zooms[i]] if zoom else [])
        if kind == "outputs":
            rep = ref_cell["rep"]
            ax.plot(rep["t"], finite(rep["y_ref"][:, i]), label="reference", **STYLE["reference"])
        if kind == "errors":
            ax.axhline(0.0, color="grey", linewidth=0.6)
        for side in SIDES:
            cell = cells.get(side)
            if cell is None:
                ax.plot([], [], label=LABEL[side] + " (no traces)", **STYLE[side])
                continue
            spread = _median_band(cell, kind, i) if classes.get(side) == ERRATIC else None
            if spread is not None:
                t, med, lo, hi = spread
                label = (LABEL[side] + f" † erratic: median of {len(cell['ok'])} ok replicas"
                         + (f" ({cell['diverged']} diverged)" if cell["diverged"] else ""))
                for target in targets:
                    target.plot(t, med, label=label, **STYLE[side])
                    target.fill_between(t, lo, hi, color=STYLE[side]["color"], alpha=0.2, linewidth=0,
                                        label=f"{side}: p{BAND[0]:g}-p{BAND[1]:g} band")
                continue
            rep = cell["rep"]
            label = LABEL[side] + ("" if cell["rep_ok"] else " (diverged)")
            for target in targets:
                target.plot(rep["t"], finite(_series(rep, kind)[:, i]), label=label, **STYLE[side])
                env = None if classes.get(side) == STABLE else _envelope(cell, kind, i)
                if env is not None:
                    target.fill_between(env[0], env[1], env[2], color=STYLE[side]["color"], alpha=0.15,
                                        linewidth=0, label=f"{side}: range over {len(cell['ok'])} runs")
        if kind == "errors":
            ylabel = axis_label(f"e{i + 1} = {names[i]} - ref", units[i])
        else:
            ylabel = axis_label(names[i], units[i])
        ax.set_ylabel(ylabel)
        ax.set_xlim(0.0, end)
        for target in targets:
            target.grid(True, alpha=0.3)
        if i == m - 1:
            for target in targets:
                target.set_xlabel("t [s]")
        if i == 0:
            ax.legend(loc="best", fontsize=7)
        if zoom:
            _zoom_first_second(zooms[i], cells, i, first=(i == 0))
    fig.suptitle(title, fontsize=10)
    # fixed margins in inches (cheaper and steadier than tight_layout): title 0.6, x label 0.5,
    # 0.45 between panels
    height, width = fig.get_figheight(), fig.get_figwidth()
    top, bottom = 1.0 - 0.6 / height, 0.5 / height
    axis_h = (height * (top - bottom) - 0.45 * (m - 1)) / m
    fig.subplots_adjust(left=0.8 / width, right=1.0 - 0.3 / width, top=top, bottom=bottom,
                        hspace=0.45 / axis_h, wspace=0.18 if zoom else None)
    return fig


def _zoom_first_second(ax, cells: Dict[str, dict], i: int, first: bool) -> None:
    """Limit a side panel to t in [0, 1] with the y range of the data there."""
    lo, hi = np.inf, -np.inf
    for side in SIDES:
        cell = cells.get(side)
        if cell is None:
            continue
        for r in cell["ok"] or [cell["rep"]]:
            u = finite(r["u"][r["t"] <= 1.0 + 1e-9, i])
            if np.isfinite(u).any():
                lo, hi = min(lo, np.nanmin(u)), max(hi, np.nanmax(u))
    ax.set_xlim(0.0, 1.0)
    if np.isfinite(lo) and np.isfinite(hi):
        pad = 0.05 * (hi - lo) if hi > lo else 1.0
        ax.set_ylim(lo - pad, hi + pad)
    if first:
        ax.set_title("first second", fontsize=8)
    ax.tick_params(labelsize=7)


def pair_figures(frame: pd.DataFrame, out_dir, files: dict, reps: Optional[dict] = None) -> List[dict]:
    """Figs. 6-8, 9-11, 12-14 (and the same for any other case found): type-1 vs type-2.
    `reps`: the cells' `replicas.Replicas` by cell key (none: every cell drawn as stable)."""
    out = Path(out_dir)
    written = []
    for case_name in case_names(frame):
        rows = {side: cell_runs(frame, case_name, PAIR[side]) for side in SIDES}
        rows = {s: r for s, r in rows.items() if not r.empty}
        if not rows:
            continue
        cells = {s: _side(frame, r) for s, r in rows.items()}
        case = case_number(case_name)
        classes = {s: reps[(case_name, *PAIR[s])].klass if reps and (case_name, *PAIR[s]) in reps else None
                   for s in cells}
        numbers = figure_numbers(case)
        for k, kind in enumerate(KINDS):
            ref = cells.get("type-2") or cells.get("type-1")
            io_kind = "input" if kind == "control" else "output"
            names = ref["names"][io_kind]
            syms = ", ".join(f"e{j + 1}" for j in range(ref["m"])) if kind == "errors" else ", ".join(names)
            caption = CAPTION[kind].format(syms=syms)
            head = f"Fig. {numbers[k]}" if numbers else "Figure"
            title = f"{head} ({case_name}): {caption}"
            stem = (f"fig{numbers[k]:02d}_{slug(case_name)}_{kind}" if numbers
                    else f"fig_{slug(case_name)}_{kind}")
            fig = _pair_figure(cells, kind, case, title, zoom_first_second=(case == 1), classes=classes)
            paths = save(fig, out, stem, files)
            written.append({"number": numbers[k] if numbers else None, "title": title, "figure": fig, **paths})
    return written


def write_figures(frame: pd.DataFrame, out_dir, files: dict, backlash_fn: Optional[Callable] = None,
                  reps: Optional[dict] = None) -> List[dict]:
    figs = []
    f1 = fig01_hysteresis(out_dir, files, backlash_fn)
    if f1 is not None:
        figs.append(f1)
    figs += pair_figures(frame, out_dir, files, reps)
    return figs
