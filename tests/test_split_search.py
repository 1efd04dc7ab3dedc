"""The split search against hand-worked tables of minutes per unit and kind."""

import numpy as np
import pandas as pd

from osdbench.data.split_search import (
    SplitRules,
    broken_rules,
    observation_gap,
    rule_report,
    search,
    split_minutes,
    unit_minutes,
)


def _table(rows: dict[str, dict[str, float]]) -> pd.DataFrame:
    return pd.DataFrame(rows).T.fillna(0.0).astype(float)


def test_unit_minutes_sums_kept_clips_only():
    manifest = pd.DataFrame({"split_unit": ["a", "a", "b", "b"], "kind": ["walk", "walk", "walk", "run"],
                             "minutes": [1.0, 2.0, 4.0, 8.0], "status": ["kept", "kept (slow)", "kept", "excluded"]})
    t = unit_minutes(manifest)
    assert t.loc["a", "walk"] == 3.0 and t.loc["b", "walk"] == 4.0 and "run" not in t.columns


def test_split_minutes_and_broken_rules_by_hand():
    t = _table({"a": {"walk": 4.0}, "b": {"walk": 1.0, "dance": 2.0}, "c": {"dance": 0.4}})
    kinds = list(t.columns)
    assign = np.array([[0, 2, 1], [0, 0, 2]])  # a train, b test, c val | a, b train, c test
    per = split_minutes(assign, t.to_numpy())
    walk, dance = kinds.index("walk"), kinds.index("dance")
    assert per[0, 0, walk] == 4.0 and per[0, 2, walk] == 1.0 and per[0, 2, dance] == 2.0 and per[0, 1, dance] == 0.4
    # first: dance in test (2.0) with none in train -> broken; walk test 1.0 >= 0.25 x 4.0 -> holds
    # second: walk in train (5.0) with none in test -> broken; dance test 0.4 < 0.25 x train's 2.0 -> broken
    assert broken_rules(per, kinds, SplitRules()).tolist() == [1, 2]


def test_search_finds_the_split_that_meets_every_rule():
    """Walk and dance each recorded by two people: the best split puts the larger walker and dancer in train, the
    smaller in test (the other way round the test split is too large), the mixed unit in validation."""
    t = _table({"w1": {"walk": 10.0}, "w2": {"walk": 3.0}, "d1": {"dance": 10.0}, "d2": {"dance": 3.0},
                "v": {"walk": 1.5, "dance": 1.0}})
    rules = SplitRules(test_share=(0.1, 0.4), min_val_minutes=2.0, max_val_share=0.2, min_train_share=0.5)
    best = search(t, rules, top=1)[0]
    assert best["broken"] == 0 and best["sizes_missed"] == 0
    assert best["split"] == {"w1": "train", "w2": "test", "d1": "train", "d2": "test", "v": "val"}
    report = rule_report(t, best["split"], rules)
    assert report.loc["walk", "train"] == 10.0 and report.loc["walk", "test"] == 3.0 and (report["broken"] == "").all()


def test_a_kind_one_person_recorded_is_reported_as_what_gives():
    t = _table({"a": {"walk": 5.0}, "b": {"walk": 2.0}, "c": {"walk": 1.0}, "s": {"sports": 1.0}})
    best = search(t, SplitRules(min_val_minutes=0.5), top=1)[0]
    assert best["broken"] == 1  # sports, one subject: on one side only wherever it goes
    assert rule_report(t, best["split"])["broken"]["sports"] != ""


def test_observation_gap_by_hand():
    """Units a (2 windows at 80 mm), b (1 at 110), c (1 at 100): a+b train -> 90 mm; c test -> 100: +11.1 %."""
    difficulty = np.array([[2.0, 80.0], [1.0, 110.0], [1.0, 100.0]])
    gap = observation_gap(np.array([[0, 0, 2], [0, 2, 1], [1, 1, 1]]), difficulty)
    assert np.allclose(gap, [100 / 90 - 1, 110 / 80 - 1, 0.0])


def test_search_prefers_the_split_whose_observation_error_is_alike():
    """Two walkers, the same minutes: the one whose observation is as hard as the training data's goes to test."""
    t = _table({"w1": {"walk": 10.0}, "w2": {"walk": 3.0}, "w3": {"walk": 3.0}, "v": {"walk": 2.0}})
    difficulty = pd.DataFrame({"windows": [10.0, 3.0, 3.0, 2.0], "obs_mpjpe": [80.0, 120.0, 82.0, 90.0]},
                              index=["w1", "w2", "w3", "v"])
    rules = SplitRules(test_share=(0.1, 0.4), min_val_minutes=2.0, max_val_share=0.3, min_train_share=0.4)
    best = search(t, rules, top=1, difficulty=difficulty)[0]
    assert best["split"]["w3"] == "test" and best["split"]["w2"] != "test"
    assert abs(best["observation_gap"]) <= rules.max_observation_gap
    blind = search(t, rules, top=8)  # without the measurement, the harder walker may be the test split
    assert any(b["split"]["w2"] == "test" for b in blind)
