"""What a person looks at: ``summary.md`` and PNG plots of a sweep folder (``cosim sweep report
DIR`` redraws them from ``sweep.json`` and ``cases.parquet``).

- ``summary.md``: the sweep (scenario, design, cluster, counts, status), each metric's spread
  over the ok cases (min, median, max, standard deviation), the best and the worst case of
  each metric with its parameters, the failures grouped by their message, and the
  sensitivity ranking.
- ``metric_<name>.png``: the metric against each swept parameter (coloured by a second swept
  parameter when there is one; a line per value of it for grids).
- ``histograms.png`` (random designs): each metric's distribution.
- ``sensitivity.png``: standardized regression coefficients (SRC: the least-squares slopes of
  the standardized metric on the standardized parameters; their squares sum to R² when the
  response is linear) for every design with at least two distinct values per parameter; for
  ``method = "sobol"`` also the first-order and total Sobol' indices
  (``scipy.stats.sobol_indices`` on the Saltelli design, see ``cosim.sweep.design``).

Labels and units of the metrics are ``cosim.results.LABELS``.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from cosim.sweep.store import SweepFolder, read_cases

SUMMARY_NAME = "summary.md"


def _label(metric: str) -> str:
    from cosim.results import LABELS

    label, unit = LABELS.get(metric, (metric, ""))
    return f"{label} [{unit}]" if unit else label


def load(path: str | Path):
    """(meta, columns as numpy arrays) of a sweep folder."""
    folder = SweepFolder(path)
    meta = folder.read_meta()
    table = read_cases(folder.path)
    cols = {} if table is None else {n: table.column(n).to_numpy(zero_copy_only=False)
                                     for n in table.column_names}  # fmt: skip
    return meta, cols


def numeric(values: np.ndarray) -> np.ndarray | None:
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return None


def src(params: list[np.ndarray], y: np.ndarray) -> tuple[list[float], float]:
    """Standardized regression coefficients of ``y`` on ``params`` (finite rows only), and
    R² of the linear fit."""
    x = np.column_stack(params)
    ok = np.isfinite(y) & np.all(np.isfinite(x), axis=1)
    x, y = x[ok], y[ok]
    if len(y) < len(params) + 2 or np.std(y) == 0:
        return [float("nan")] * len(params), float("nan")
    sd = np.std(x, axis=0)
    if np.any(sd == 0):
        return [float("nan")] * len(params), float("nan")
    xs = (x - x.mean(axis=0)) / sd
    ys = (y - y.mean()) / np.std(y)
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(len(ys)), xs]), ys, rcond=None)
    fit = np.column_stack([np.ones(len(ys)), xs]) @ coef
    r2 = 1.0 - float(np.sum((ys - fit) ** 2) / np.sum((ys - ys.mean()) ** 2))
    return [float(c) for c in coef[1:]], r2


def sobol(meta: dict, y: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """First-order and total Sobol' indices of ``y`` (in case order of the Saltelli design)."""
    from scipy.stats import sobol_indices

    spec = meta["spec"]
    d, n = len(spec["parameters"]), spec["samples"]
    if spec["method"] != "sobol" or len(y) != n * (d + 2) or not np.all(np.isfinite(y)):
        return None
    f_a, f_b = y[:n][None, :], y[n : 2 * n][None, :]
    f_ab = y[2 * n :].reshape(d, n)[:, None, :]
    res = sobol_indices(func={"f_A": f_a, "f_B": f_b, "f_AB": f_ab}, n=n)
    # one output: scipy returns (d,) arrays (or (1, d))
    return (np.asarray(res.first_order).reshape(-1, d)[0],
            np.asarray(res.total_order).reshape(-1, d)[0])


def _fmt(x) -> str:
    if isinstance(x, float | np.floating):
        x = float(x)
        if not math.isfinite(x):
            return str(x)
        if x != 0 and (abs(x) >= 1e5 or abs(x) < 1e-3):
            return f"{x:.4e}"
        return f"{x:.4g}"
    return str(x)


def summary_markdown(meta: dict, cols: dict) -> str:
    spec = meta["spec"]
    names = [p["name"] for p in spec["parameters"]]
    metrics = spec["metrics"]
    counts = meta.get("counts", {})
    n = meta.get("cases", 0)
    cl = meta.get("cluster", {})
    lines = [
        f"# Sweep {meta.get('sweep_id', '?')}", "",
        f"- scenario: `{meta['scenario']['name']}` ({meta['scenario']['path']}), stop time "
        f"{meta['scenario']['stop_time']:g} s, backend {spec['backend']}",
        f"- design: {spec['method']}" + (f", {spec['samples']} samples, seed {spec['seed']}"
                                         if spec["method"] != "grid" else "")
        + f"; {n} cases over {', '.join(f'`{x}`' for x in names)}",
        f"- cluster: {cl.get('kind', '?')}, {cl.get('workers', '?')} worker(s)"
        + (f" at {cl['address']}" if cl.get("address") else ""),
        f"- status: **{meta.get('status', '?')}**"
        + (f" — {meta['error']}" if meta.get("error") else "")
        + f"; {counts.get('ok', 0)} ok, {counts.get('failed', 0)} failed, "
          f"{n - counts.get('done', 0)} not run",
        f"- started {meta.get('started', '')}, ended {meta.get('ended', '') or '—'}", "",
    ]  # fmt: skip
    if not cols:
        lines.append("No case finished.")
        return "\n".join(lines) + "\n"
    ok = cols["status"] == "ok"
    if "wall_time_s" in cols and ok.any():
        w = cols["wall_time_s"][ok]
        lines += [f"- wall time per case (on its worker): median {_fmt(np.median(w))} s, "
                  f"max {_fmt(np.max(w))} s", ""]  # fmt: skip
    lines += ["## Metrics over the ok cases", "",
              "| metric | min | median | max | std |", "|---|---:|---:|---:|---:|"]  # fmt: skip
    for m in metrics:
        y = cols[m][ok]
        y = y[np.isfinite(y)]
        if y.size:
            lines.append(f"| {_label(m)} | {_fmt(y.min())} | {_fmt(np.median(y))} | "
                         f"{_fmt(y.max())} | {_fmt(np.std(y))} |")  # fmt: skip
    lines += ["", "## Best and worst case of each metric", "",
              "| metric | best (lowest) | case | worst (highest) | case |",
              "|---|---:|---|---:|---|"]  # fmt: skip
    for m in metrics:
        y = np.where(ok, cols[m], np.nan)
        if not np.isfinite(y).any():
            continue
        lo, hi = int(np.nanargmin(y)), int(np.nanargmax(y))

        def where(i):
            return f"{int(cols['case'][i])}: " + ", ".join(
                f"{x} = {_fmt(cols[x][i])}" for x in names)

        lines.append(f"| {_label(m)} | {_fmt(y[lo])} | {where(lo)} | {_fmt(y[hi])} | "
                     f"{where(hi)} |")  # fmt: skip
    sens = sensitivity(meta, cols)
    if sens:
        lines += ["", "## Sensitivity", "",
                  "Standardized regression coefficients (SRC) of each metric on the swept "
                  "parameters (ok cases; R² of the linear fit — SRC rank parameters well when it "
                  "is near 1)" + ("; Sobol' first-order S1 and total ST indices" if any(
                      s.get("sobol") for s in sens.values()) else "") + ".", "",
                  "| metric | R² | " + " | ".join(f"SRC {x}" for x in names)
                  + (" | " + " | ".join(f"S1 / ST {x}" for x in names)
                     if any(s.get("sobol") for s in sens.values()) else "") + " |",
                  "|---|---:|" + "---:|" * (len(names) * (2 if any(
                      s.get("sobol") for s in sens.values()) else 1))]  # fmt: skip
        for m, s in sens.items():
            row = f"| {_label(m)} | {_fmt(s['r2'])} | " + " | ".join(_fmt(c) for c in s["src"])
            if any(v.get("sobol") for v in sens.values()):
                so = s.get("sobol")
                row += " | " + " | ".join(
                    f"{_fmt(a)} / {_fmt(b)}" for a, b in zip(*so, strict=True)
                ) if so else " | " + " | ".join("—" for _ in names)
            lines.append(row + " |")
    lines += within_lines(meta, cols)
    fails = cols["error"][~ok]
    if len(fails):
        lines += ["", "## Failures", "", "| cases | message | e.g. case |", "|---:|---|---|"]
        by = Counter(fails.tolist())
        for msg, count in by.most_common(20):
            first = int(cols["case"][~ok][fails.tolist().index(msg)])
            lines.append(f"| {count} | {msg.replace('|', '/')} | {first} |")
    return "\n".join(lines) + "\n"


def within(meta: dict, cols: dict) -> np.ndarray:
    """Per case: ok and every metric of ``[sweep.outputs] limits`` at or below its limit."""
    ok = cols["status"] == "ok"
    for m, limit in meta["spec"].get("limits", {}).items():
        ok = ok & (np.nan_to_num(cols[m], nan=np.inf) <= limit)
    return ok


def within_lines(meta: dict, cols: dict) -> list[str]:
    """summary.md's tolerance section: how many cases kept every limit, and for each value of
    the first swept parameter the values of the others where they did (the map's rows)."""
    limits = meta["spec"].get("limits", {})
    if not limits:
        return []
    names = [p["name"] for p in meta["spec"]["parameters"]]
    inside, n = within(meta, cols), len(cols["status"])
    said = " and ".join(f"{_label(m)} ≤ {_fmt(v)}" for m, v in limits.items())
    lines = ["", "## Within the limits", "",
             f"{int(inside.sum())} of {n} cases kept {said} (a failed case did not)."]  # fmt: skip
    first = numeric(cols[names[0]]) if names else None
    if first is not None and len(names) >= 2 and meta["spec"]["method"] == "grid":
        lines += ["", f"| {names[0]} | cases within | {', '.join(names[1:])} where within |",
                  "|---:|---:|---|"]  # fmt: skip
        for value in np.unique(first):
            sel = first == value
            where = [", ".join(_fmt(cols[x][i]) for x in names[1:])
                     for i in np.flatnonzero(sel & inside)]  # fmt: skip
            lines.append(f"| {_fmt(value)} | {int((sel & inside).sum())} of {int(sel.sum())} | "
                         f"{'; '.join(where) or '—'} |")  # fmt: skip
    return lines


def sensitivity(meta: dict, cols: dict) -> dict:
    names = [p["name"] for p in meta["spec"]["parameters"]]
    ok = cols["status"] == "ok"
    xs = [numeric(cols[x]) for x in names]
    if any(x is None for x in xs) or ok.sum() < len(names) + 2:
        return {}
    out = {}
    for m in meta["spec"]["metrics"]:
        y = np.where(ok, cols[m], np.nan)
        coef, r2 = src([x for x in xs], y)
        entry: dict = {"src": coef, "r2": r2}
        so = sobol(meta, np.asarray(cols[m], dtype=float)) if len(y) == meta["cases"] else None
        if so is not None:
            entry["sobol"] = so
        out[m] = entry
    return out


def write_report(path: str | Path, plots: bool = True) -> list[Path]:
    """``summary.md`` and (``plots``) the PNGs of the sweep folder ``path``."""
    path = Path(path)
    meta, cols = load(path)
    (path / SUMMARY_NAME).write_text(summary_markdown(meta, cols), encoding="utf-8")
    files = [path / SUMMARY_NAME]
    if plots and cols and (cols["status"] == "ok").any():
        files += plot_all(meta, cols, path)
    return files


def plot_all(meta: dict, cols: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = meta["spec"]
    names = [p["name"] for p in spec["parameters"]]
    metrics = spec["metrics"]
    ok = cols["status"] == "ok"
    files = []
    grid = spec["method"] == "grid"
    for m in metrics:
        y = cols[m][ok]
        if not np.isfinite(y).any():
            continue
        fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names) + 1, 3.6),
                                 squeeze=False)  # fmt: skip
        for j, (ax, x) in enumerate(zip(axes[0], names, strict=True)):
            xv = cols[x][ok]
            other = names[1 - j] if len(names) >= 2 and j < 2 else (names[0] if len(names) >= 2
                                                                     else None)  # fmt: skip
            xn = numeric(xv)
            if other is not None and numeric(cols[other][ok]) is not None:
                c = numeric(cols[other][ok])
                if grid and len(np.unique(c)) <= 8 and xn is not None:
                    for k, val in enumerate(np.unique(c)):
                        sel = c == val
                        order = np.argsort(xn[sel])
                        ax.plot(xn[sel][order], y[sel][order], "o-", ms=3, lw=1,
                                color=plt.cm.viridis(k / max(1, len(np.unique(c)) - 1)),
                                label=f"{other} = {_fmt(val)}")  # fmt: skip
                    ax.legend(fontsize=6)
                else:
                    sc = ax.scatter(xv if xn is None else xn, y, c=c, s=8, cmap="viridis")
                    fig.colorbar(sc, ax=ax, label=other)
            else:
                if grid and xn is not None:
                    order = np.argsort(xn)
                    ax.plot(xn[order], y[order], "o-", ms=3, lw=1)
                else:
                    ax.scatter(xv, y, s=8)
            unit = meta.get("runner", {}).get("units", {}).get(x, "")
            ax.set_xlabel(f"{x} [{unit}]" if unit and unit != "1" else x)
            ax.set_ylabel(_label(m))
            ax.grid(alpha=0.3)
        fig.suptitle(f"{meta.get('name', '')}: {_label(m)} against the swept parameters")
        fig.tight_layout()
        files.append(_save(fig, out / f"metric_{m}.png"))
    if not grid:
        ms = [m for m in metrics if np.isfinite(cols[m][ok]).any()]
        if ms:
            ncol = min(3, len(ms))
            nrow = math.ceil(len(ms) / ncol)
            fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
            for ax, m in zip(axes.flat, ms, strict=False):
                y = cols[m][ok]
                ax.hist(y[np.isfinite(y)], bins=min(50, max(5, int(np.sqrt(ok.sum())))))
                ax.set_xlabel(_label(m))
                ax.set_ylabel("cases")
                ax.grid(alpha=0.3)
            for ax in list(axes.flat)[len(ms):]:
                ax.axis("off")
            fig.suptitle(f"{meta.get('name', '')}: metric distributions ({int(ok.sum())} cases)")
            fig.tight_layout()
            files.append(_save(fig, out / "histograms.png"))
    files += tolerance_maps(meta, cols, out, plt)
    sens = sensitivity(meta, cols)
    if sens and len(names) >= 1:
        fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(sens) * len(names)), 4))
        width = 0.8 / len(names)
        keys = list(sens)
        for j, x in enumerate(names):
            ax.bar(np.arange(len(keys)) + j * width, [abs(sens[k]["src"][j]) for k in keys],
                   width, label=f"|SRC| {x}")  # fmt: skip
            if any("sobol" in sens[k] for k in keys):
                ax.scatter(np.arange(len(keys)) + j * width,
                           [sens[k]["sobol"][1][j] if "sobol" in sens[k] else np.nan
                            for k in keys], marker="_", s=200, color="k",
                           label="Sobol' total index" if j == 0 else None)  # fmt: skip
        ax.set_xticks(np.arange(len(keys)) + 0.4 - width / 2)
        ax.set_xticklabels([_label(k) for k in keys], rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("sensitivity (dimensionless)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, axis="y")
        fig.suptitle("sensitivity ranking")
        fig.tight_layout()
        files.append(_save(fig, out / "sensitivity.png"))
    return files


def tolerance_maps(meta: dict, cols: dict, out: Path, plt) -> list[Path]:
    """For a grid over two numeric parameters with ``limits``: each limited metric over the
    grid (colour, logarithmic when it spans more than a factor 100), the limit's contour and
    the cases within every limit marked (``map_<metric>.png``)."""
    from matplotlib.colors import LogNorm

    spec = meta["spec"]
    names = [p["name"] for p in spec["parameters"]]
    limits = spec.get("limits", {})
    if not limits or spec["method"] != "grid" or len(names) != 2:
        return []
    x, y = numeric(cols[names[0]]), numeric(cols[names[1]])
    if x is None or y is None:
        return []
    xs, ys = np.unique(x), np.unique(y)
    if len(xs) < 2 or len(ys) < 2:
        return []
    ok, inside = cols["status"] == "ok", within(meta, cols)
    units = meta.get("runner", {}).get("units", {})
    files = []
    for m, limit in limits.items():
        grid = np.full((len(ys), len(xs)), np.nan)
        for i in np.flatnonzero(ok):
            grid[np.searchsorted(ys, y[i]), np.searchsorted(xs, x[i])] = cols[m][i]
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        finite = grid[np.isfinite(grid)]
        log = finite.size and finite.min() > 0 and finite.max() > 100 * finite.min()
        norm = LogNorm() if log else None  # a crash beside centimetres
        mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis", norm=norm)
        fig.colorbar(mesh, ax=ax, label=_label(m))
        if np.isfinite(grid).sum() >= 4 and np.nanmin(grid) < limit < np.nanmax(grid):
            ax.contour(xs, ys, grid, levels=[limit], colors="w", linewidths=1.5)
        ax.plot(x[inside], y[inside], "w+", ms=7, label="within every limit")
        ax.plot(x[ok & ~inside], y[ok & ~inside], "rx", ms=6, label="outside")
        ax.plot(x[~ok], y[~ok], "ks", ms=5, mfc="none", label="failed")
        for ax_set, name in ((ax.set_xlabel, names[0]), (ax.set_ylabel, names[1])):
            unit = units.get(name, "")
            ax_set(f"{name} [{unit}]" if unit and unit != "1" else name)
        ax.legend(fontsize=7, loc="best")
        ax.set_title(f"{meta.get('name', '')}: {_label(m)}, limit {_fmt(limit)} (white line)",
                     fontsize=9)  # fmt: skip
        fig.tight_layout()
        files.append(_save(fig, out / f"map_{m}.png"))
    return files


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path
