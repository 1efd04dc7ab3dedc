"""Subject splits with the same kinds of motion on both sides, searched over every assignment of split units.

Human3.6M's protocol splits by subject and every subject performs the same actions, so a test walk is judged
by a model that has seen other people walk. A split of the CMU clips by subject need not be like that: a kind
of motion recorded by one subject alone lands on one side only. The rules a split is held to here:

* **coverage**: every kind of motion in the test split has at least ``min_share`` of its test minutes in the
  training split, and every kind of :data:`KEY_KINDS` in the training split at least ``min_share`` of its
  training minutes in the test split, and none of those in validation alone (the same kinds, in comparable
  amounts, on both sides);
* **size**: the test split holds ``test_share`` of all minutes, the validation split at least
  ``min_val_minutes`` and at most ``max_val_share``, the training split at least ``min_train_share``;
* **observation alike**: where each unit's observation error is given (:func:`search`'s ``difficulty``: its
  windows and mean observation MPJPE), the test split's window-weighted observation MPJPE within
  ``max_observation_gap`` of the training split's (a test split the estimator finds harder than its training
  data changes the motion as well as the person);
* no unit in two splits (an assignment gives each unit one split).

:func:`search` scores all 3^U assignments of the U units (U <= 16: 43 M assignments in chunks) and returns the
best: fewest broken coverage rules, then the observation rule, then the sizes met, then the fewest key kinds
missing from validation, then the most even key kinds (the smallest train/test minute ratio over them, the
larger the better). What no assignment meets is what the data cannot give: the rows of the best split's
:func:`rule_report` say which rule and by how much.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

#: the kinds that must appear on both sides (issue 54): the motion families a table is read for
KEY_KINDS = ("walk", "run", "jump", "dance", "sports", "martial arts")
SPLITS = ("train", "val", "test")
TRAIN, VAL, TEST = range(3)


@dataclass(frozen=True)
class SplitRules:
    min_share: float = 0.25
    test_share: tuple[float, float] = (0.12, 0.3)
    min_val_minutes: float = 2.0
    max_val_share: float = 0.2
    min_train_share: float = 0.6
    max_observation_gap: float = 0.10


def unit_minutes(manifest: pd.DataFrame) -> pd.DataFrame:
    """Minutes of motion per split unit (rows) and kind (columns) of the manifest's kept clips
    (``osdbench/data/assets/cmu_manifest.csv``: columns split_unit, kind, minutes, status)."""
    kept = manifest[manifest["status"].astype(str).str.startswith("kept")]
    table = kept.pivot_table(index="split_unit", columns="kind", values="minutes", aggfunc="sum", fill_value=0.0)
    return table.astype(float)


def split_minutes(assign: np.ndarray, minutes: np.ndarray) -> np.ndarray:
    """(N, 3, K) minutes per split and kind of N assignments (N, U) (values 0 train, 1 val, 2 test) of units
    whose minutes per kind are (U, K)."""
    onehot = (assign[..., None] == np.arange(3)).astype(minutes.dtype)  # (N, U, 3)
    return np.einsum("nus,uk->nsk", onehot, minutes)


def broken_rules(per_split: np.ndarray, kinds: list[str], rules: SplitRules) -> np.ndarray:
    """(N,) how many coverage rules each of N assignments breaks (:func:`split_minutes`' (N, 3, K))."""
    train, test = per_split[:, TRAIN], per_split[:, TEST]
    key = np.array([k in KEY_KINDS for k in kinds])
    test_side = (test > 0) & (train < rules.min_share * test)  # a test kind the training split barely has
    train_side = key & (train > 0) & (test < rules.min_share * train)  # a key training kind the test lacks
    # a key kind of the data kept out of training and test both (in validation alone)
    neither = key & (per_split.sum(1) > 0) & (train <= 0) & (test <= 0)
    return test_side.sum(-1) + train_side.sum(-1) + neither.sum(-1)


def sizes_missed(per_split: np.ndarray, rules: SplitRules) -> np.ndarray:
    """(N,) how many of the size rules (test share, validation minutes and share, training share) each
    assignment misses."""
    totals = per_split.sum(-1)  # (N, 3)
    share = totals / totals.sum(-1, keepdims=True)
    lo, hi = rules.test_share
    return (((share[:, TEST] < lo) | (share[:, TEST] > hi)).astype(int)
            + (totals[:, VAL] < rules.min_val_minutes).astype(int) + (share[:, VAL] > rules.max_val_share).astype(int)
            + (share[:, TRAIN] < rules.min_train_share).astype(int))


def observation_gap(assign: np.ndarray, difficulty: np.ndarray) -> np.ndarray:
    """(N,) test's window-weighted observation MPJPE over train's, minus 1, for N assignments (N, U) of units
    whose (windows, observation MPJPE) are ``difficulty`` (U, 2); 0 where a side has no window."""
    windows, mpjpe = difficulty[:, 0], difficulty[:, 1]
    onehot = (assign[..., None] == np.arange(3)).astype(np.float64)  # (N, U, 3)
    count = np.einsum("nus,u->ns", onehot, windows)
    error = np.einsum("nus,u->ns", onehot, windows * mpjpe)
    train = error[:, TRAIN] / np.maximum(count[:, TRAIN], 1e-12)
    test = error[:, TEST] / np.maximum(count[:, TEST], 1e-12)
    both = (count[:, TRAIN] > 0) & (count[:, TEST] > 0)
    return np.where(both, test / np.maximum(train, 1e-12) - 1.0, 0.0)


def val_kinds_missing(per_split: np.ndarray, kinds: list[str]) -> np.ndarray:
    """(N,) how many key kinds present in the data the validation split has no minute of."""
    key = [i for i, k in enumerate(kinds) if k in KEY_KINDS]
    present = per_split.sum(1)[:, key] > 0
    return (present & (per_split[:, VAL][:, key] <= 0)).sum(-1)


def evenness(per_split: np.ndarray, kinds: list[str]) -> np.ndarray:
    """(N,) the smallest min/max ratio of train and test minutes over the key kinds present anywhere (1: as
    many minutes of each on both sides; 0: some key kind on one side only)."""
    key = [i for i, k in enumerate(kinds) if k in KEY_KINDS]
    train, test = per_split[:, TRAIN][:, key], per_split[:, TEST][:, key]
    present = (train + test) > 0
    ratio = np.where(present, np.minimum(train, test) / np.maximum(np.maximum(train, test), 1e-12), 1.0)
    return ratio.min(-1)


def search(table: pd.DataFrame, rules: SplitRules = SplitRules(), top: int = 5, chunk: int = 200_000,
           fixed: dict[str, int] | None = None, difficulty: pd.DataFrame | None = None) -> list[dict]:
    """The ``top`` best assignments of ``table``'s units (:func:`unit_minutes`) to train / val / test: each a dict
    of ``split`` (unit -> split name), ``broken`` (coverage rules broken), ``observation_gap`` (test's
    observation MPJPE over train's, minus 1; 0 without ``difficulty``), ``sizes_missed``,
    ``val_kinds_missing``, ``evenness``.
    ``fixed``: units held in a split (name -> 0 train, 1 val, 2 test). ``difficulty``: per unit (index as
    ``table``'s) columns ``windows`` and ``obs_mpjpe``; an assignment whose gap exceeds
    ``rules.max_observation_gap`` ranks after every one that meets it (and has no more broken coverage rules)."""
    units, kinds = [str(u) for u in table.index], [str(k) for k in table.columns]
    if len(units) > 16:
        raise ValueError(f"{len(units)} split units: the exhaustive search takes at most 16 (3^16 assignments)")
    minutes = table.to_numpy(dtype=np.float64)
    hardness = (np.zeros((len(units), 2)) if difficulty is None else
                difficulty.set_axis([str(u) for u in difficulty.index]).loc[units, ["windows", "obs_mpjpe"]]
                .to_numpy(dtype=np.float64))
    fixed = {str(k): int(v) for k, v in (fixed or {}).items()}
    free = [i for i, u in enumerate(units) if u not in fixed]
    best: list[tuple] = []
    total = 3 ** len(free)
    powers = 3 ** np.arange(len(free))
    for lo in range(0, total, chunk):
        codes = np.arange(lo, min(total, lo + chunk))
        assign = np.empty((len(codes), len(units)), dtype=np.int64)
        assign[:, free] = (codes[:, None] // powers) % 3
        for u, s in fixed.items():
            assign[:, units.index(u)] = s
        per_split = split_minutes(assign, minutes)
        gap = observation_gap(assign, hardness)
        score = np.stack([broken_rules(per_split, kinds, rules), (np.abs(gap) > rules.max_observation_gap),
                          sizes_missed(per_split, rules), val_kinds_missing(per_split, kinds),
                          -evenness(per_split, kinds), np.abs(gap)], -1)
        order = np.lexsort(score.T[::-1])[:top]
        best += [(tuple(score[i]), assign[i].copy()) for i in order]
        best = sorted(best, key=lambda b: b[0])[:top]
    gaps = {tuple(a): float(observation_gap(a[None], hardness)[0]) for _, a in best}
    return [{"split": {u: SPLITS[s] for u, s in zip(units, a)}, "broken": int(sc[0]),
             "observation_gap": gaps[tuple(a)], "sizes_missed": int(sc[2]), "val_kinds_missing": int(sc[3]),
             "evenness": float(-sc[4])} for sc, a in best]


def rule_report(table: pd.DataFrame, split: dict[str, str], rules: SplitRules = SplitRules()) -> pd.DataFrame:
    """Minutes per kind (rows) and split (columns) of one assignment, with the coverage rule each kind breaks
    (empty where it holds)."""
    rows = []
    for kind in table.columns:
        m = {s: float(sum(table.loc[u, kind] for u in table.index if split[str(u)] == s)) for s in SPLITS}
        broken = []
        if m["test"] > 0 and m["train"] < rules.min_share * m["test"]:
            broken.append(f"train has {m['train']:.2f} min, under {rules.min_share:g} x test's {m['test']:.2f}")
        if kind in KEY_KINDS and m["train"] > 0 and m["test"] < rules.min_share * m["train"]:
            broken.append(f"test has {m['test']:.2f} min, under {rules.min_share:g} x train's {m['train']:.2f}")
        if kind in KEY_KINDS and m["val"] > 0 and m["train"] <= 0 and m["test"] <= 0:
            broken.append("in validation alone")
        rows.append({"kind": kind, **{s: round(m[s], 2) for s in SPLITS}, "broken": "; ".join(broken)})
    return pd.DataFrame(rows).set_index("kind")
