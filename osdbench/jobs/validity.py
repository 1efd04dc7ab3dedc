"""``osdbench report validity``: does the benchmark behave like Human3.6M + TRACE?

For every row of Tables 3, 4 and 5 (``reports/{optimal_state,ckf_ratios,physics_metrics}<suffix>.csv``) and
every metric with a paper value: ours relative to our TRACE row beside the paper's relative to its TRACE row,
the difference, and whether the cell was a calibration target (``osdbench data calibrate``) or held out;
Spearman and Kendall rank agreement per metric across the rows of Tables 3-4; the issue's targets checked;
a scatter plot of ours vs the paper's relative values. A row whose value on a metric is within
2 sqrt(sd_i^2 + sd_j^2) (sd over seeds) of another row's of the same table is marked unresolved there.

Writes ``reports/validity<suffix>.{csv,md,png}`` (suffix as the tables', e.g. ``_synthetic``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from osdbench.jobs.calibration import LEARNED_ROW, TARGETS
from osdbench.plumbing import outputs

TABLES = {"optimal_state": "Table 3", "ckf_ratios": "Table 4", "physics_metrics": "Table 5"}
RANK_METRICS = ("mpjpe", "mpjpe_g", "grp", "accel")
CLOSE_METRICS = ("mpjpe", "mpjpe_g", "grp")
TABLE5_LOWER = ("gd", "friction", "velocity", "skating")
OBSERVATION = "TRACE"


def _metrics(df: pd.DataFrame) -> list[str]:
    return [c[: -len("_mean")] for c in df.columns if c.endswith("_mean") and f"paper_{c[:-5]}" in df.columns]


def unresolved(df: pd.DataFrame, m: str) -> pd.Series:
    """Per row: True where another row of the table is within 2 combined seed SDs on metric m."""
    mean = df[f"{m}_mean"].to_numpy(float)
    sd = np.nan_to_num(df.get(f"{m}_std", pd.Series(np.zeros(len(df)))).to_numpy(float))
    gap = np.abs(mean[:, None] - mean[None, :])
    band = 2.0 * np.sqrt(sd[:, None] ** 2 + sd[None, :] ** 2)
    close = (gap <= band) & ~np.eye(len(df), dtype=bool)
    return pd.Series(close.any(1), index=df.index)


def relative_table(reports: Path, suffix: str = "") -> pd.DataFrame:
    """Long table: one line per (table, row, metric) of the rows other than TRACE that the paper reports."""
    lines = []
    for stem, table in TABLES.items():
        path = reports / f"{stem}{suffix}.csv"
        if not path.exists():
            raise FileNotFoundError(f"{path}: not found; run `osdbench sweep ablation={stem}` (with the same "
                                    "overrides) first")
        df = pd.read_csv(path)
        if OBSERVATION not in set(df["row"]):
            raise ValueError(f"{path}: no row named {OBSERVATION!r} (the reference of the relative values)")
        ref = df[df["row"] == OBSERVATION].iloc[0]
        for m in _metrics(df):
            # the rows the paper reports (our own rows, without a paper figure, are neither compared nor counted
            # when telling the paper's rows apart)
            paper_rows = df[(df["row"] == OBSERVATION) | np.isfinite(df[f"paper_{m}"])]
            flags = unresolved(paper_rows, m)
            for i, r in paper_rows.iterrows():
                if r["row"] == OBSERVATION:
                    continue
                ours, paper = r[f"{m}_mean"] / ref[f"{m}_mean"], r[f"paper_{m}"] / ref[f"paper_{m}"]
                target = table == "Table 4" and r["row"] == LEARNED_ROW[0] and m == "mpjpe"
                lines.append({"table": table, "row": r["row"], "metric": m, "ours": float(r[f"{m}_mean"]),
                              "ours_sd": float(r.get(f"{m}_std", np.nan)), "paper": float(r[f"paper_{m}"]),
                              "ours_rel": float(ours), "paper_rel": float(paper), "diff": float(ours - paper),
                              "role": "target" if target else "held out", "unresolved": bool(flags[i]),
                              "seeds": str(r.get("seeds", ""))})
    return pd.DataFrame(lines)


def rank_agreement(rel: pd.DataFrame) -> pd.DataFrame:
    """Spearman and Kendall between ours and the paper's relative values across the rows of Tables 3-4 (TRACE
    counted once at 1, a row in both tables once)."""
    from scipy.stats import kendalltau, spearmanr

    out = []
    t34 = rel[rel["table"].isin(["Table 3", "Table 4"])]
    for m in sorted(set(t34["metric"]), key=list(TARGETS).index):
        d = t34[t34["metric"] == m].drop_duplicates("row")
        ours = np.r_[1.0, d["ours_rel"].to_numpy()]
        paper = np.r_[1.0, d["paper_rel"].to_numpy()]
        out.append({"metric": m, "rows": len(ours), "spearman": float(spearmanr(ours, paper).statistic),
                    "kendall": float(kendalltau(ours, paper).statistic)})
    return pd.DataFrame(out)


def targets(rel: pd.DataFrame, ranks: pd.DataFrame, reports: Path, suffix: str) -> list[dict]:
    """The issue's targets, each with what we measured and pass/fail."""
    checks = []
    held = rel[rel["table"].isin(["Table 3", "Table 4"]) & (rel["role"] == "held out")
               & rel["metric"].isin(CLOSE_METRICS)].drop_duplicates(["row", "metric"])
    for _, r in held.iterrows():
        checks.append({"target": f"|ours/TRACE - paper/TRACE| <= 0.05: {r['row']} {r['metric']}",
                       "measured": f"{r['ours_rel']:.2f} vs {r['paper_rel']:.2f}", "ok": abs(r["diff"]) <= 0.05})
    for _, r in ranks[ranks["metric"].isin(RANK_METRICS)].iterrows():
        checks.append({"target": f"Spearman >= 0.9 across Tables 3-4: {r['metric']}",
                       "measured": f"{r['spearman']:.2f}", "ok": r["spearman"] >= 0.9})
    t5 = rel[(rel["table"] == "Table 5") & (rel["row"] == "OSDCap")].set_index("metric")
    for m in TABLE5_LOWER:
        if m in t5.index:
            checks.append({"target": f"Table 5: OSDCap lowers {m} relative to TRACE",
                           "measured": f"{t5.loc[m, 'ours_rel']:.2f} (paper {t5.loc[m, 'paper_rel']:.2f})",
                           "ok": t5.loc[m, "ours_rel"] < 1.0})
    if "gp" in t5.index:
        ours, paper = t5.loc["gp", "ours"], t5.loc["gp", "paper"]
        checks.append({"target": "Table 5: OSDCap's GP within 2x of the paper's", "measured": f"{ours:.1f} vs {paper}",
                       "ok": paper / 2 <= ours <= 2 * paper})
    main = reports / f"main_results{suffix}.csv"
    if main.exists():
        df = pd.read_csv(main)
        trace = df[df["row"] == OBSERVATION]
        if len(trace):
            r = trace.iloc[0]
            for m in _metrics(df):
                ratio = r[f"{m}_mean"] / r[f"paper_{m}"]
                checks.append({"target": f"TRACE row within +-10 % of Table 1: {m}",
                               "measured": f"{r[f'{m}_mean']:.1f} vs {r[f'paper_{m}']}", "ok": abs(ratio - 1) <= 0.10})
    return checks


def scatter(rel: pd.DataFrame, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    rel = rel[np.isfinite(rel["paper_rel"]) & np.isfinite(rel["ours_rel"])]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    colors = plt.get_cmap("tab20").colors
    for i, (m, d) in enumerate(rel.groupby("metric", sort=False)):
        for role, marker in (("held out", "o"), ("target", "*")):
            dd = d[d["role"] == role]
            if len(dd):
                ax.scatter(dd["paper_rel"], dd["ours_rel"], marker=marker, s=160 if role == "target" else 30,
                           color=colors[(2 * i) % 20 + (i // 10) % 2], edgecolor="k" if role == "target" else None,
                           label=f"{m}" + (" (target)" if role == "target" else ""), alpha=0.85)
    lo = float(np.nanmin(np.r_[rel["ours_rel"], rel["paper_rel"], 0.3]))
    hi = float(np.nanmax(np.r_[rel["ours_rel"], rel["paper_rel"], 1.2]))
    ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="ours = paper")
    ax.fill_between([lo, hi], [lo - 0.05, hi - 0.05], [lo + 0.05, hi + 0.05], color="gray", alpha=0.15,
                    label="±0.05")
    ax.set(xlabel="paper: row / TRACE", ylabel="ours: row / TRACE", title=title, xscale="log", yscale="log")
    ticks = [t for t in (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0) if lo / 1.5 <= t <= hi * 1.5]
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_minor_formatter(NullFormatter())
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_yticks(ticks, [f"{t:g}" for t in ticks])
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def to_markdown(rel: pd.DataFrame, ranks: pd.DataFrame, checks: list[dict], title: str) -> str:
    lines = [f"# {title}", "",
             "Every row's value relative to the TRACE row of its own table, ours beside the paper's "
             "(paper values labelled; ours from the CSVs named below). `target`: the one learned calibration "
             "target (`osdbench data calibrate --learned-trials`); every other cell is held out. "
             "`unresolved`: another row of the same table is within 2 combined seed SDs on that metric.", "",
             "## Targets", "", "| target | measured | met |", "|---|---|---|"]
    lines += [f"| {c['target']} | {c['measured']} | {'yes' if c['ok'] else '**no**'} |" for c in checks]
    n_ok = sum(c["ok"] for c in checks)
    lines += ["", f"{n_ok} of {len(checks)} met.", "", "## Rank agreement across the rows of Tables 3-4", "",
              "| metric | rows | Spearman | Kendall |", "|---|---|---|---|"]
    lines += [f"| {r.metric} | {r.rows} | {r.spearman:.2f} | {r.kendall:.2f} |" for r in ranks.itertuples()]
    lines += ["", "## Relative values", "",
              "| table | row | metric | ours | ours / TRACE | paper / TRACE | difference | role | resolved |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rel.itertuples():
        sd = "" if np.isnan(r.ours_sd) or r.ours_sd == 0 else f" ± {r.ours_sd:.1f}"
        lines.append(f"| {r.table} | {r.row} | {r.metric} | {r.ours:.1f}{sd} | {r.ours_rel:.2f} | "
                     f"{r.paper_rel:.2f} (paper) | {r.diff:+.2f} | {r.role} | "
                     f"{'unresolved' if r.unresolved else 'yes'} |")
    return "\n".join(lines) + "\n"


def main(cfg) -> int:
    from osdbench.plumbing.outputs import csv_suffix

    reports = Path(cfg.reports_dir)
    suffix = csv_suffix(cfg)
    rel = relative_table(reports, suffix)
    ranks = rank_agreement(rel)
    checks = targets(rel, ranks, reports, suffix)
    stem = reports / f"validity{suffix}"
    title = "Validity: the benchmark against Human3.6M + TRACE" + (f" ({suffix.strip('_')})" if suffix else "")
    outputs.write_table(rel, stem.with_suffix(".csv"), index=False)
    outputs.write_text(stem.with_suffix(".md"), to_markdown(rel, ranks, checks, title))
    scatter(rel, stem.parent / f"{stem.name}.png", title)
    for ext in (".csv", ".md", ".png"):
        print(f"wrote {stem.with_suffix(ext)}")
    print(ranks.round(2).to_string(index=False))
    print(f"targets met: {sum(c['ok'] for c in checks)} of {len(checks)}")
    return 0
