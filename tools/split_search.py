"""Which subject split of the shipped CMU clips puts the same kinds of motion on both sides (issue 54, item 1)?

    python tools/split_search.py [--manifest osdbench/data/assets/cmu_manifest.csv] [--out reports/split_search]

Every assignment of the manifest's split units to train / val / test is scored by the rules of
``osdbench.data.split_search`` (coverage of each kind on both sides, sizes); writes ``<out>.md`` with the best
assignments, the minutes per kind and split of the best one and of the split in ``configs/dataset/cmu.yaml``,
and the rules no assignment meets (what the data cannot give).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from osdbench.data.split_search import SplitRules, rule_report, search, unit_minutes
from osdbench.jobs.bench.timing import machine
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose


def configured_split(units: list[str]) -> dict[str, str]:
    d = compose(["dataset=cmu"]).dataset
    split = {u: "train" for u in units}
    split.update({str(u): "test" for u in d.test_subjects})
    split.update({str(u): "val" for u in d.val_subjects})
    return split


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", default="osdbench/data/assets/cmu_manifest.csv")
    ap.add_argument("--out", default="reports/split_search")
    ap.add_argument("--top", type=int, default=5)
    a = ap.parse_args()
    rules = SplitRules()
    table = unit_minutes(pd.read_csv(a.manifest))
    t0 = time.perf_counter()
    best = search(table, rules, top=a.top)
    elapsed = time.perf_counter() - t0
    lines = ["# Subject splits with the same kinds of motion on both sides", "",
             f"`python tools/split_search.py` ({len(table)} split units, {3 ** len(table):,} assignments, "
             f"{elapsed:.0f} s on {machine('cpu')['cpu']}). Rules ({rules}): a kind in test "
             f"has >= {rules.min_share:g} x its test minutes in train; a key kind in train >= {rules.min_share:g} x "
             "its train minutes in test, and none in validation alone; test "
             f"{rules.test_share[0]:g}-{rules.test_share[1]:g} of all minutes, validation >= "
             f"{rules.min_val_minutes:g} min and <= {rules.max_val_share:g}, train >= {rules.min_train_share:g}.", "",
             "| rank | test units | validation units | coverage rules broken | size rules missed | key kinds not in "
             "validation | evenness |", "|---|---|---|---|---|---|---|"]
    for i, b in enumerate(best, 1):
        units = {s: ", ".join(u for u, x in b["split"].items() if x == s) for s in ("test", "val")}
        lines.append(f"| {i} | {units['test']} | {units['val']} | {b['broken']} | {b['sizes_missed']} | "
                     f"{b['val_kinds_missing']} | {b['evenness']:.2f} |")
    for title, split in (("The best assignment", best[0]["split"]),
                         ("The split in configs/dataset/cmu.yaml", configured_split([str(u) for u in table.index]))):
        report = rule_report(table, split, rules)
        lines += ["", f"## {title}: minutes per kind", "", outputs.markdown_table(report.reset_index())]
    out = Path(a.out)
    outputs.write_text(out.with_name(out.name + ".md"), "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
