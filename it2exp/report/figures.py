"""Figures: Fig. 1 (backlash loop) and Figs. 6-14 (outputs, errors, control signals per case).

A subplot per output or input, names and units from the trace file; matplotlib's object API (no
pyplot). How stable, erratic and unclassified cells are drawn: docs/report-paper.md ("Figures").
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from . import paper_values
from .cells import PAIR, SIDES, case_number
from .frame import case_names, cell_runs, channels, horizon, representative, traces_of
from .replicas import BAND, ERRATIC, STABLE

STYLE = {"reference": dict(color="black", linestyle="--", linewidth=1.2),
         "type-1": dict(color="tab:blue", linestyle="-.", linewidth=1.3),
         "type-2": dict(color="tab:red", linestyle="-", linewidth=1.3)}
LABEL = {"type-1": "type-1 [24] (type1 + baseline)", "type-2": "type-2 IAIT2F (it2 + iait2f)"}
CAPTION = {"outputs": "Output trajectories ({syms}) tracking the reference signals",
           "errors": "Tracking errors ({syms})", "control": "Control signals ({syms})"}
PNG_DPI = 150
# Fig. 1 input and parameters (Sec. 2, Remark 1)
FIG1 = dict(amplitude=6.5, omega=2.3, alpha=1.0, c=3.1635, b1=0.345, w0=0.0, t_end=10.0, dt=1e-3)


def save(fig: Figure, out_dir: Path, stem: str, files: dict) -> Dict[str, Path]:
    """The figure as `<stem>.png` and `<stem>.pdf` into `files` (path: bytes); the PDF
    without its creation date, so reruns on the same traces give the same bytes."""
    paths = {}
    for ext, kwargs in (("png", {"dpi": PNG_DPI}), ("pdf", {"metadata": {"CreationDate": None}})):
        buf = io.BytesIO()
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
    """A float copy with NaN for every non-finite value (matplotlib leaves a gap there)."""
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "case"


# --------------------------------------------------------------------------- Fig. 1
def _default_backlash() -> Optional[Callable]:
    try:
        from it2exp.hysteresis import backlash
    except ImportError:
        return None
    return backlash


def fig01_hysteresis(out_dir, files: dict, backlash_fn: Optional[Callable] = None) -> Optional[dict]:
    """Fig. 1: omega = P[v] against v for v = 6.5 sin 2.3t, alpha = 1, c = 3.1635, B1 = 0.345, omega(0) = 0;
    None (nothing written) when no backlash operator is available."""
    fn, p = backlash_fn or _default_backlash(), FIG1
    if fn is None:
        return None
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
    return run["y"] - run["y_ref"] if kind == "errors" else run["y" if kind == "outputs" else "u"]


def _side(frame: pd.DataFrame, rows: pd.DataFrame) -> dict:
    """What a figure draws of one cell: its ok runs' traces, its representative run, its names,
    units and horizon."""
    meta, m = frame.attrs["files"][rows["path"].iloc[0]], channels(frame, rows)
    ok, rep = rows[rows["status"] == "ok"], representative(rows)
    return {"m": m, "ok": traces_of(ok), "rep": traces_of(rep)[0], "rep_ok": bool((rep["status"] == "ok").all()),
            "diverged": len(rows) - len(ok), "horizon": horizon(frame, rows),
            "names": {"output": names(meta, "output_names", m, "y"), "input": names(meta, "input_names", m, "u")},
            "units": {"output": names(meta, "output_units", m), "input": names(meta, "input_units", m)}}


def _stack(side: dict, kind: str, i: int):
    """(t, runs x samples) of channel i over the ok runs, (None, None) for fewer than two or other grids."""
    runs = side["ok"]
    if len(runs) < 2 or any(r["t"].shape != runs[0]["t"].shape for r in runs):
        return None, None
    return runs[0]["t"], np.stack([finite(_series(r, kind)[:, i]) for r in runs])


def _envelope(side: dict, kind: str, i: int):
    """(t, min, max) pointwise over the ok runs, None for fewer than two, other grids or no spread
    (identical runs: a band would add nothing but a legend entry)."""
    t, stack = _stack(side, kind, i)
    if stack is None or np.isnan(stack).all():
        return None
    lo, hi = np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
    return (t, lo, hi) if np.nanmax(hi - lo) > 0 else None


def _median_band(side: dict, kind: str, i: int):
    """(t, median, p5, p95) pointwise over the ok replicas, or None when fewer than two share a grid."""
    t, stack = _stack(side, kind, i)
    return None if stack is None else (t, np.nanmedian(stack, axis=0), *np.nanpercentile(stack, BAND, axis=0))


def _draw_side(targets: list, side: str, cell: dict, kind: str, i: int, klass: Optional[str]) -> None:
    """One side of the pair on the panels `targets`: an erratic cell's median and p5-p95 band, else its
    representative run (with the range over its runs when unclassified)."""
    spread = _median_band(cell, kind, i) if klass == ERRATIC else None
    if spread is not None:
        t, med, lo, hi = spread
        label = (LABEL[side] + f" † erratic: median of {len(cell['ok'])} ok replicas"
                 + (f" ({cell['diverged']} diverged)" if cell["diverged"] else ""))
        for target in targets:
            target.plot(t, med, label=label, **STYLE[side])
            target.fill_between(t, lo, hi, color=STYLE[side]["color"], alpha=0.2, linewidth=0,
                                label=f"{side}: p{BAND[0]:g}-p{BAND[1]:g} band")
        return
    rep, label = cell["rep"], LABEL[side] + ("" if cell["rep_ok"] else " (diverged)")
    for target in targets:
        target.plot(rep["t"], finite(_series(rep, kind)[:, i]), label=label, **STYLE[side])
        env = None if klass == STABLE else _envelope(cell, kind, i)
        if env is not None:
            target.fill_between(*env, color=STYLE[side]["color"], alpha=0.15, linewidth=0,
                                label=f"{side}: range over {len(cell['ok'])} runs")


def _pair_figure(cells: Dict[str, dict], kind: str, title: str, zoom: bool, classes: Dict[str, Optional[str]]):
    """m stacked panels over 0..horizon; with `zoom` (case 1's controls), a side panel per row for t in [0, 1]."""
    ref_cell = cells.get("type-2") or cells.get("type-1")
    ref = ref_cell["rep"]
    m, io_kind = ref_cell["m"], "input" if kind == "control" else "output"
    names, units = ref_cell["names"][io_kind], ref_cell["units"][io_kind]
    fig = Figure(figsize=(9.5 if zoom else 7.5, 1.0 + 2.3 * m))
    grid = fig.add_gridspec(m, 2 if zoom else 1, width_ratios=[3.2, 1.0] if zoom else None)
    axes = [fig.add_subplot(grid[i, 0]) for i in range(m)]
    zooms = [fig.add_subplot(grid[i, 1]) for i in range(m)] if zoom else []
    for i, ax in enumerate(axes):
        targets = [ax] + ([zooms[i]] if zoom else [])
        if kind == "outputs":
            ax.plot(ref["t"], finite(ref["y_ref"][:, i]), label="reference", **STYLE["reference"])
        if kind == "errors":
            ax.axhline(0.0, color="grey", linewidth=0.6)
        for side in SIDES:
            if side not in cells:
                ax.plot([], [], label=LABEL[side] + " (no traces)", **STYLE[side])
            else:
                _draw_side(targets, side, cells[side], kind, i, classes.get(side))
        ax.set_ylabel(axis_label(f"e{i + 1} = {names[i]} - ref" if kind == "errors" else names[i], units[i]))
        ax.set_xlim(0.0, max(c["horizon"] for c in cells.values()))
        for target in targets:
            target.grid(True, alpha=0.3)
            if i == m - 1:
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
    u = [finite(r["u"][r["t"] <= 1.0 + 1e-9, i]) for cell in cells.values() for r in cell["ok"] or [cell["rep"]]]
    u = np.concatenate(u) if u else np.array([])
    ax.set_xlim(0.0, 1.0)
    if np.isfinite(u).any():
        lo, hi = np.nanmin(u), np.nanmax(u)
        pad = 0.05 * (hi - lo) if hi > lo else 1.0
        ax.set_ylim(lo - pad, hi + pad)
    if first:
        ax.set_title("first second", fontsize=8)
    ax.tick_params(labelsize=7)


def pair_figures(frame: pd.DataFrame, out_dir, files: dict, reps: Optional[dict] = None) -> List[dict]:
    """Figs. 6-8, 9-11, 12-14 (and the next numbers for any other paper case; unnumbered for other
    cases): type-1 vs type-2. `reps`: the cells' `replicas.Replicas` by cell key (none: every cell
    drawn as unclassified)."""
    written = []
    for case_name in case_names(frame):
        rows = {side: cell_runs(frame, case_name, PAIR[side]) for side in SIDES}
        cells = {s: _side(frame, r) for s, r in rows.items() if not r.empty}
        if not cells:
            continue
        case = case_number(case_name)
        classes = {s: getattr((reps or {}).get((case_name, *PAIR[s])), "klass", None) for s in cells}
        # a paper case's numbers, the next ones for any other case N, none for a case without a number
        numbers = None if case is None else paper_values.FIGURES.get(case, tuple(3 * case + 3 + k for k in range(3)))
        ref = cells.get("type-2") or cells.get("type-1")
        for k, kind in enumerate(CAPTION):
            names = ref["names"]["input" if kind == "control" else "output"]
            syms = ", ".join(f"e{j + 1}" for j in range(ref["m"])) if kind == "errors" else ", ".join(names)
            title = f"{f'Fig. {numbers[k]}' if numbers else 'Figure'} ({case_name}): {CAPTION[kind].format(syms=syms)}"
            stem = f"fig{numbers[k]:02d}_{slug(case_name)}_{kind}" if numbers else f"fig_{slug(case_name)}_{kind}"
            fig = _pair_figure(cells, kind, title, zoom=(case == 1 and kind == "control"), classes=classes)
            written.append({"number": numbers[k] if numbers else None, "title": title, "figure": fig,
                            **save(fig, Path(out_dir), stem, files)})
    return written


def write_figures(frame: pd.DataFrame, out_dir, files: dict, backlash_fn: Optional[Callable] = None,
                  reps: Optional[dict] = None) -> List[dict]:
    """Fig. 1 (when a backlash operator is available) and the pair figures of every case."""
    f1 = fig01_hysteresis(out_dir, files, backlash_fn)
    return ([f1] if f1 is not None else []) + pair_figures(frame, out_dir, files, reps)
