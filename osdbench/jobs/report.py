"""Result tables and plots: ``reports/<ablation>.csv`` from a sweep's stored trials, and
``osdbench report`` rendering Markdown + LaTeX (best per column in bold, paper values beside ours) and
plots (per-metric bars vs the paper, a trajectory figure, the Kalman-gain diagonal over time).

Every number in a rendered table comes from the CSV, which comes from stored runs; paper numbers are in
their own ``paper_<metric>`` columns and labelled "paper" wherever shown.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from osdbench.core.metrics import HIGHER_IS_BETTER
from osdbench.jobs import by_kind
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose, group_options
from osdbench.plumbing.outputs import csv_suffix, run_group

SIGNED = {"foot_float"}  # metrics whose best value is the one nearest 0

log = logging.getLogger("osdbench.jobs.report")

UNITS = {"mpjpe": "mm", "mpjpe_g": "mm", "mpjpe_pa": "mm", "pck": "%", "cps": "mm", "grp": "mm",
         "accel": "mm/frame²", "gp": "mm", "gd": "mm", "friction": "mm/frame", "velocity": "mm/frame",
         "skating": "%", "foot_float": "mm"}
LABELS = {"mpjpe": "MPJPE", "mpjpe_g": "MPJPE-G", "mpjpe_pa": "MPJPE-PA", "pck": "PCK", "cps": "CPS",
          "grp": "GRP", "accel": "Accel", "gp": "GP", "gd": "GD", "friction": "Friction",
          "velocity": "Velocity", "skating": "Foot-skating", "foot_float": "Foot height in contact"}


def paper_values(cfg, row) -> dict:
    by_ds = cfg.ablation.get("paper_by_dataset") or {}
    ds = str(cfg.dataset.name)
    if ds in by_ds and row.name in by_ds[ds]:
        return dict(by_ds[ds][row.name])
    return dict(row.get("paper") or {})


def ablation_frame(cfg, results: dict[int, list[dict]]) -> pd.DataFrame:
    """One row per table row: mean/std over seeds per metric, paper values, provenance."""
    records = []
    for i, row in enumerate(cfg.ablation.rows):
        runs = results.get(i, [])
        if not runs:
            continue
        rec = {"row": row.name, "n_params": int(runs[0]["n_params"]),
               "online": bool(runs[0]["online"]), "train_time_s": float(np.mean([r["train_time_s"] for r in runs])),
               # batched evaluation time per test frame (batch = trainer.batch_size windows, the worker's threads)
               "cost_us_per_frame": float(np.mean([1e6 * r.get("eval_time_s", np.nan) / max(1, r.get(
                   "n_test_windows", 1) * int(cfg.dataset.window)) for r in runs]))}
        paper = paper_values(cfg, row)
        for m in cfg.ablation.metrics:
            vals = np.array([r["metrics"][m]["mean"] for r in runs])
            rec[f"{m}_mean"] = float(vals.mean())
            rec[f"{m}_std"] = float(vals.std(ddof=0))
            rec[f"paper_{m}"] = paper.get(m, np.nan)
        rec["paper_n_params"] = paper.get("n_params", np.nan)
        rec["seeds"] = " ".join(str(r["seed"]) for r in sorted(runs, key=lambda r: r["seed"]))
        rec["dataset"] = runs[0]["dataset"]
        rec["profile"] = runs[0]["profile"]
        rec["git_commit"] = runs[0]["git_commit"]
        records.append(rec)
    return pd.DataFrame.from_records(records)


def write_ablation_csv(cfg, study) -> Path:
    from optuna.trial import TrialState

    results: dict[int, list[dict]] = {}
    seen = set()
    for t in sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number):
        key = (int(t.params["row"]), int(t.params["seed"]))
        if key in seen:
            continue
        seen.add(key)
        results.setdefault(key[0], []).append(json.loads(t.user_attrs["result"]))
    df = ablation_frame(cfg, results)
    out = Path(cfg.reports_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{cfg.ablation.name}{csv_suffix(cfg)}.csv"
    outputs.write_table(df, path, index=False, float_format="%.4f")
    per_kind = by_kind.by_kind_frame(cfg, results)
    if len(per_kind):
        outputs.write_table(per_kind, by_kind.by_kind_path(path), index=False, float_format="%.4f")
    return path




# =========================================================================================
# rendering
# =========================================================================================
def _metrics_of(df: pd.DataFrame) -> list[str]:
    return [c[: -len("_mean")] for c in df.columns if c.endswith("_mean")]


def _best(df: pd.DataFrame, m: str) -> int:
    col = df[f"{m}_mean"].abs() if m in SIGNED else df[f"{m}_mean"]  # signed metrics: best is nearest 0
    if col.isna().all():
        return -1
    return int(col.idxmax() if HIGHER_IS_BETTER.get(m) else col.idxmin())


def _num(v) -> str:
    return "n/a" if v is None or pd.isna(v) else f"{v:.1f}"


def _fmt_params(n) -> str:
    if n is None or (isinstance(n, float) and np.isnan(n)) or n == 0:
        return "-"
    return f"{n / 1e6:.2f}M" if n >= 1e5 else f"{int(n):,}"


def to_markdown(df: pd.DataFrame, title: str, cost: bool = False) -> str:
    metrics = _metrics_of(df)
    multi_seed = df["seeds"].astype(str).str.contains(" ").any()
    cost = cost and "cost_us_per_frame" in df.columns
    head = ["row", "#params"] + (["online", "cost [µs/frame]"] if cost else []) + [
        f"{LABELS.get(m, m)} [{UNITS.get(m, '')}] (paper)" for m in metrics]
    lines = [f"### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    best = {m: _best(df, m) for m in metrics}
    for i, r in df.iterrows():
        name = str(r["row"]).replace("|", "\\|")  # a pipe in a row's name would split its cell
        cells = [name + ("" if r.get("online", True) else " (offline)"), _fmt_params(r["n_params"])]
        if cost:
            cells += ["yes" if r.get("online", True) else "no", f"{r['cost_us_per_frame']:.1f}"]
        row_multi = " " in str(r["seeds"])  # a one-seed row has no spread to show
        for m in metrics:
            v = _num(r[f"{m}_mean"]) + (f" ± {_num(r[f'{m}_std'])}" if multi_seed and row_multi else "")
            if best[m] == i:
                v = f"**{v}**"
            p = r.get(f"paper_{m}")
            cells.append(f"{v} ({p:.1f})" if p is not None and not pd.isna(p) else f"{v} (-)")
        lines.append("| " + " | ".join(cells) + " |")
    r0 = df.iloc[0]
    commits = ", ".join(f"`{c}`" for c in dict.fromkeys(df["git_commit"].astype(str)))
    seed_sets = list(dict.fromkeys(df["seeds"].astype(str)))
    seeds = seed_sets[0] if len(seed_sets) == 1 else "per row (" + " / ".join(seed_sets) + ")"
    datasets = list(dict.fromkeys(df["dataset"].astype(str)))
    data = (f"dataset `{datasets[0]}`" if len(datasets) == 1 else
            "evaluated on " + " / ".join(f"`{d}`" for d in datasets) + " (per row: its name)")
    lines += ["", f"Ours: {data}, profile `{r0['profile']}`, seeds {seeds}, commit(s) "
              f"{commits}. Mean ± std over seeds where a row has several. In parentheses: the paper's number "
              "(Human3.6M / its dataset), not ours. "
              "Bold: best of ours per column. Accel is mm/frame² (the paper labels it mm/s²)."
              + (" Cost: the batched evaluation's wall time per test frame (batches of trainer.batch_size "
                 "windows, the sweep worker's threads; filter, dynamics and network together)." if cost else "")]
    return "\n".join(lines) + "\n"


def to_latex(df: pd.DataFrame, title: str) -> str:
    metrics = _metrics_of(df)
    best = {m: _best(df, m) for m in metrics}
    cols = "l|c|" + "cc" * len(metrics)
    head = " & ".join(["Method", r"\#params"] + [f"{LABELS.get(m, m)} & paper" for m in metrics])
    lines = [r"\begin{table}[t]", r"\centering", r"\scriptsize", rf"\begin{{tabular}}{{{cols}}}", r"\toprule",
             head + r" \\", r"\midrule"]
    for i, r in df.iterrows():
        cells = [str(r["row"]).replace("_", r"\_").replace("%", r"\%"), _fmt_params(r["n_params"])]
        for m in metrics:
            v = _num(r[f"{m}_mean"])
            cells.append(rf"\textbf{{{v}}}" if best[m] == i else v)
            p = r.get(f"paper_{m}")
            cells.append(f"{p:.1f}" if p is not None and not pd.isna(p) else "-")
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}",
              rf"\caption{{{title} (ours on {df.iloc[0]['dataset']}, profile {df.iloc[0]['profile']}; "
              r"'paper' columns: the paper's numbers).}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def curve_plot(cfg, df: pd.DataFrame, path: Path) -> Path:
    """Metric against a row parameter, one line per group: the ablation's ``curve`` ({x_label, metrics}) and
    each row's ``group`` and ``x`` (e.g. the dropout ablation: MPJPE against the missing fraction)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = cfg.ablation.curve
    spec = {str(r.name): (str(r.group), float(r.x)) for r in cfg.ablation.rows}
    d = df.assign(group=[spec[str(n)][0] for n in df["row"]], x=[spec[str(n)][1] for n in df["row"]])
    metrics = [m for m in curve.metrics if f"{m}_mean" in d.columns]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.4 * len(metrics), 3.2), squeeze=False)
    for ax, m in zip(axes[0], metrics):
        for g, dd in d.groupby("group", sort=False):
            dd = dd.sort_values("x")
            ax.errorbar(dd["x"], dd[f"{m}_mean"], yerr=dd[f"{m}_std"], marker="o", capsize=3, label=g)
        ax.set(title=f"{LABELS.get(m, m)} [{UNITS.get(m, '')}]", xlabel=str(curve.x_label))
    axes[0][0].legend(fontsize=7)
    fig.suptitle(str(cfg.ablation.title), fontsize=10)
    fig.tight_layout()
    outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


#: row names longer than this (characters) are numbered on the bar plots' axes, with a key under the plots
MAX_TICK_LABEL = 30


def tick_labels(names: list[str]) -> tuple[list[str], str | None]:
    """The bar plots' x tick labels for rows ``names`` and the key under the plots: the names themselves and no
    key, or, when one is longer than :data:`MAX_TICK_LABEL`, the numbers 1 ... N and a key "i: name" per line."""
    if max(map(len, names), default=0) <= MAX_TICK_LABEL:
        return list(names), None
    return [str(i + 1) for i in range(len(names))], "\n".join(f"{i + 1}: {n}" for i, n in enumerate(names))


def bar_plot(df: pd.DataFrame, title: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = _metrics_of(df)
    names = [str(r) for r in df["row"]]
    ticks, key = tick_labels(names)
    keyed = key is not None
    key_height = 0.18 * len(names) if keyed else 0.0  # inches under the plots for the key
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.0 * len(metrics), 3.6 + key_height), squeeze=False)
    x = np.arange(len(df))
    for ax, m in zip(axes[0], metrics):
        ax.bar(x - 0.2, df[f"{m}_mean"], 0.4, yerr=df[f"{m}_std"], label="ours", color="tab:cyan")
        ax.bar(x + 0.2, df[f"paper_{m}"].astype(float), 0.4, label="paper", color="tab:gray", alpha=0.6)
        ax.set_title(f"{LABELS.get(m, m)} [{UNITS.get(m, '')}]", fontsize=9)
        ax.set_xticks(x, ticks, rotation=0 if keyed else 60, ha="center" if keyed else "right", fontsize=7)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    if keyed:
        fig.text(0.01, 0.01, key, fontsize=7, va="bottom", ha="left")
        fig.tight_layout(rect=(0, key_height / (3.6 + key_height) + 0.02, 1, 1))
    else:
        fig.tight_layout()
    outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def trajectory_plots(cfg, out_dir: Path) -> list[Path]:
    """Root path and one joint over time (GT / observation / OSDCap) and the Kalman-gain diagonal of the
    root translation axes over time (the paper's Fig. 4 idea), from the default OSDCap run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from osdbench.core import state
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.training.evaluate import evaluate
    from osdbench.training.lightning_module import OSDModule
    from osdbench.training.runner import read_checkpoint, run_dir

    rcfg = compose([f"profile={cfg.get('profile_name', 'default')}", "filter=kalmannet",
                    "dynamics=pd_inertia_bias", f"dataset={cfg.dataset.name}", f"runs_dir={cfg.runs_dir}",
                    f"cache_dir={cfg.cache_dir}",
                    f"name={run_group(cfg)}/OSDCap"])
    ckpt = run_dir(rcfg) / "checkpoints" / "final.ckpt"
    if not ckpt.exists():
        log.info("no trained OSDCap run at %s: skipping trajectory plots", ckpt)
        return []
    module = OSDModule(rcfg)
    module.load_state_dict(read_checkpoint(ckpt))  # weights_only: a checkpoint runs no code
    dm = MotionDataModule(rcfg)
    dm.setup()
    _, kept = evaluate(module.system, dm.test_set, batch_size=8, keep_outputs=1)
    dt = 1.0 / float(rcfg.dataset.fps)
    t = np.arange(kept["q"].shape[1]) * dt
    paths = []
    # the lowest point of the left foot: the observation's by the average skeleton (the TRACE rows' FK)
    from osdbench.core.skeleton import CONTACT_KEYPOINTS
    from osdbench.simulators.kinematics import ForwardKinematics

    left = list(CONTACT_KEYPOINTS[0])
    foot = {"q_gt": kept["p_gt"][0][:, left, 2].min(-1), "q": kept["p"][0][:, left, 2].min(-1),
            "q_obs": ForwardKinematics()(torch.from_numpy(kept["q_obs"][0]).float())[:, left, 2].min(-1)[0].numpy()}
    stance = kept["contacts"][0][:, 0] > 0.5
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    for key, lab, col in (("q_gt", "ground truth", "tab:red"), ("q_obs", "observation", "tab:purple"),
                          ("q", "OSDCap (ours)", "tab:cyan")):
        q = torch.from_numpy(kept[key][0]).double()
        root = state.root_position(q).numpy()
        axes[0].plot(root[:, 0], root[:, 1], label=lab, color=col)
        axes[1].plot(t, root[:, 2], color=col)
        axes[2].plot(t, state.joint_angles(q)[:, 1, 1].numpy(), color=col)  # left knee flexion
        axes[3].plot(t, foot[key], color=col)
    axes[3].fill_between(t, 0, 1, where=stance, transform=axes[3].get_xaxis_transform(), color="0.9",
                         label="GT contact")
    gap = {k: 1000 * float(np.mean(foot[k][stance] - foot["q_gt"][stance])) if stance.any() else float("nan")
           for k in ("q", "q_obs")}
    axes[0].set(title="root path (top view) [m]", xlabel="x", ylabel="y")
    axes[0].axis("equal")
    axes[1].set(title="root height [m]", xlabel="time [s]")
    axes[2].set(title="left knee flexion [rad]", xlabel="time [s]")
    axes[3].set(title=f"left foot, lowest point [m]\nduring contact vs GT: OSDCap {gap['q']:+.0f} mm, "
                      f"obs. {gap['q_obs']:+.0f} mm", xlabel="time [s]")
    axes[3].title.set_fontsize(8.5)
    axes[3].legend(fontsize=7, loc="upper right")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{dm.test_set.names[0]} ({rcfg.dataset.name}, profile {rcfg.profile_name})", fontsize=9)
    fig.tight_layout()
    p = out_dir / f"{cfg.ablation.name}{csv_suffix(cfg)}_trajectory.png"
    outputs.save_figure(fig, p, dpi=110)
    plt.close(fig)
    paths.append(p)
    if "k_diag" in kept:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        kd = kept["k_diag"][0]
        for i, axis in enumerate("xyz"):
            ax.plot(t, kd[:, state.ROOT_POS][:, i], label=f"K root {axis}")
        ax.set(title="Kalman gain diagonal, root translation", xlabel="time [s]", ylabel="gain")
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = out_dir / f"{cfg.ablation.name}{csv_suffix(cfg)}_kalman_gain.png"
        outputs.save_figure(fig, p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


REQUIRED_COLUMNS = ("row", "seeds", "n_params", "dataset", "profile", "git_commit")


def read_table(csv_path: Path, rows: list[str] | None = None) -> pd.DataFrame:
    """An ablation CSV, checked: readable, not empty, the columns the renderers use (every ``_mean`` with its
    ``_std``), each row once and, given the table's ``rows``, only those; NaN cells reported."""
    try:
        df = pd.read_csv(csv_path, dtype={"git_commit": str})  # an all-digit hash keeps its leading zeros
    except pd.errors.EmptyDataError:
        raise ValueError(f"{csv_path}: empty file; rerun `osdbench sweep` for this ablation") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as e:
        raise ValueError(f"{csv_path}: not a readable CSV ({str(e).splitlines()[0]})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if not _metrics_of(df):
        missing.append("<metric>_mean")
    if missing:
        raise ValueError(f"{csv_path}: column '{missing[0]}' missing (expected {', '.join(REQUIRED_COLUMNS)} and "
                         "<metric>_mean/_std columns, as `osdbench sweep` writes)")
    if len(df) == 0:
        raise ValueError(f"{csv_path}: no rows; rerun `osdbench sweep` for this ablation")
    rerun = "rerun `osdbench sweep` for this ablation (it rewrites the file)"
    no_std = [m for m in _metrics_of(df) if f"{m}_std" not in df.columns]
    if no_std:
        raise ValueError(f"{csv_path}: column '{no_std[0]}_std' missing beside '{no_std[0]}_mean'; {rerun}")
    names = df["row"].astype(str)
    twice = names[names.duplicated()].tolist()
    if twice:
        raise ValueError(f"{csv_path}: row {twice[0]!r} appears more than once; {rerun}")
    stray = [r for r in names if rows is not None and r not in rows]
    if stray:
        raise ValueError(f"{csv_path}: row {stray[0]!r} is not a row of this table ({', '.join(rows)}); {rerun}")
    numeric = [c for c in df.columns if c.endswith(("_mean", "_std")) or c == "n_params"]
    for c in numeric:
        values = pd.to_numeric(df[c], errors="coerce")
        bad = np.flatnonzero(values.isna().to_numpy() & df[c].notna().to_numpy())
        if bad.size:
            raise ValueError(f"{csv_path}: column '{c}', row {df['row'].iloc[bad[0]]!r}: {df[c].iloc[bad[0]]!r} is "
                             "not a number; fix the cell or rerun `osdbench sweep` for this ablation")
        df[c] = values
    for m in _metrics_of(df):
        for i in np.flatnonzero(df[f"{m}_mean"].isna().to_numpy()):
            log.warning("%s: row %r has no value for %s (rendered as n/a)", csv_path, df["row"].iloc[i], m)
    return df


def render(cfg, csv_path: Path, plots: bool = True) -> list[Path]:
    df = read_table(csv_path, [str(r.name) for r in cfg.ablation.rows])
    title = str(cfg.ablation.title)
    stem = csv_path.with_suffix("")
    md = stem.with_suffix(".md")
    outputs.write_text(md, to_markdown(df, title, cost=bool(cfg.ablation.get("cost_column", False))))
    tex = stem.with_suffix(".tex")
    outputs.write_text(tex, to_latex(df, title))
    written = [md, tex]
    commit = str(df["git_commit"].iloc[0]) if len(df) else None
    per_kind = by_kind.render(csv_path, title, [str(r.name) for r in cfg.ablation.rows], commit)
    if per_kind is not None:
        written.append(per_kind)
    if plots:
        written.append(bar_plot(df, title, stem.parent / f"{stem.name}_bars.png"))
        if cfg.ablation.get("curve"):
            written.append(curve_plot(cfg, df, stem.parent / f"{stem.name}.png"))
        try:
            written += trajectory_plots(cfg, stem.parent)
        except Exception as e:  # noqa: BLE001 - a missing/old checkpoint must not block the tables
            log.warning("trajectory plots skipped: %s", e)
    return written


def main(overrides: list[str]) -> int:
    names = [o.split("=", 1)[1] for o in overrides if o.startswith("ablation=")]
    rest = [o for o in overrides if not o.startswith("ablation=")]
    names = names or group_options("ablation")
    any_done = False
    for name in names:
        cfg = compose(rest + [f"ablation={name}"])
        path = Path(cfg.reports_dir) / f"{name}{csv_suffix(cfg)}.csv"
        if not path.exists():
            print(f"{path}: not found (run `osdbench sweep ablation={name}` first)")
            continue
        for p in render(cfg, path, plots=bool(cfg.get("plots", True))):
            print(f"wrote {p}")
        any_done = True
    return 0 if any_done else 1

