"""Which subject split of the shipped CMU clips puts the same kinds of motion on both sides (issue 54, item 1)?

    python tools/split_search.py [--manifest osdbench/data/assets/cmu_manifest.csv] [--out reports/split_search]

Every assignment of the manifest's split units to train / val / test is scored by the rules of
``osdbench.data.split_search`` (coverage of each kind on both sides, the observation's error alike on both
sides, sizes); each unit's observation error is measured on the benchmark built with every unit in one split
(``observation`` as configured, the dataset's own windows). Writes ``<out>.md`` with the best
assignments, the minutes per kind and split of the best one and of the split in ``configs/dataset/cmu.yaml``,
and the rules no assignment meets (what the data cannot give).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from osdbench.data.split_search import SPLITS, SplitRules, observation_gap, rule_report, search, unit_minutes
from osdbench.jobs.bench.timing import machine
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose


def configured_split(units: list[str]) -> dict[str, str]:
    d = compose(["dataset=cmu"]).dataset
    split = {u: "train" for u in units}
    split.update({str(u): "test" for u in d.test_subjects})
    split.update({str(u): "val" for u in d.val_subjects})
    return split


def unit_difficulty(overrides: list[str]) -> pd.DataFrame:
    """Per split unit: ``windows`` and the observation's mean MPJPE over them (mm), the dataset built with no
    test or validation subjects (every unit's clips drawn and windowed as in training)."""
    from osdbench.data.datamodule import windows_for
    from osdbench.data.datasets import load_dataset, split
    from osdbench.jobs.calibration import observation_metrics

    cfg = compose(["dataset=cmu", "dataset.test_subjects=[]", "dataset.val_subjects=[]", *overrides])
    seqs = split(load_dataset(cfg), "train")
    rows = {}
    for unit in sorted({str(s.meta["subject"]) for s in seqs}):
        clips = [s for s in seqs if str(s.meta["subject"]) == unit]
        windows = windows_for(clips, cfg) if max(s.n_frames for s in clips) >= int(cfg.dataset.window) else []
        rows[unit] = {"windows": len(windows),
                      "obs_mpjpe": observation_metrics(windows, skeleton=str(cfg.model.skeleton))["mpjpe"]
                      if len(windows) else 0.0}
    return pd.DataFrame(rows).T


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", default="osdbench/data/assets/cmu_manifest.csv")
    ap.add_argument("--out", default="reports/split_search")
    ap.add_argument("--top", type=int, default=5)
    ap.add_argument("overrides", nargs="*", help="config overrides for the observation measurement")
    a = ap.parse_args()
    rules = SplitRules()
    table = unit_minutes(pd.read_csv(a.manifest))
    difficulty = unit_difficulty(a.overrides)
    t0 = time.perf_counter()
    best = search(table, rules, top=a.top, difficulty=difficulty)
    elapsed = time.perf_counter() - t0
    lines = ["# Subject splits with the same kinds of motion on both sides", "",
             f"`python tools/split_search.py` ({len(table)} split units, {3 ** len(table):,} assignments, "
             f"{elapsed:.0f} s on {machine('cpu')['cpu']}). Rules ({rules}): a kind in test "
             f"has >= {rules.min_share:g} x its test minutes in train; a key kind in train >= {rules.min_share:g} x "
             "its train minutes in test, and none in validation alone; test "
             f"{rules.test_share[0]:g}-{rules.test_share[1]:g} of all minutes, validation >= "
             f"{rules.min_val_minutes:g} min and <= {rules.max_val_share:g}, train >= {rules.min_train_share:g}; "
             f"the test split's observation MPJPE within {rules.max_observation_gap:.0%} of train's.", "",
             "| rank | test units | validation units | coverage rules broken | observation gap | size rules missed "
             "| key kinds not in validation | evenness |", "|---|---|---|---|---|---|---|---|"]
    for i, b in enumerate(best, 1):
        units = {s: ", ".join(u for u, x in b["split"].items() if x == s) for s in ("test", "val")}
        lines.append(f"| {i} | {units['test']} | {units['val']} | {b['broken']} | {b['observation_gap']:+.1%} | "
                     f"{b['sizes_missed']} | "
                     f"{b['val_kinds_missing']} | {b['evenness']:.2f} |")
    for title, split in (("The best assignment", best[0]["split"]),
                         ("The split in configs/dataset/cmu.yaml", configured_split([str(u) for u in table.index]))):
        report = rule_report(table, split, rules)
        gap = observation_gap(np.array([[SPLITS.index(split[str(u)]) for u in table.index]]),
                              difficulty.loc[[str(u) for u in table.index], ["windows", "obs_mpjpe"]].to_numpy())[0]
        lines += ["", f"## {title}: minutes per kind (observation gap {gap:+.1%})", "",
                  outputs.markdown_table(report.reset_index())]
    lines += ["", "## Each unit's observation error", "",
              outputs.markdown_table(difficulty.round(1).rename_axis("unit").reset_index())]
    out = Path(a.out)
    outputs.write_text(out.with_name(out.name + ".md"), "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
