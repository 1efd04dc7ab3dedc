"""Results per kind of motion: the windows' kinds, the per-kind summary, the table and its rendering."""

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from osdbench.plumbing.config import compose


def test_windows_carry_their_clips_kind(smoke_windows, smoke_cache):
    """Each window's kind is its clip's action; the synthetic clips name theirs (S<subject>_<family>_<k>)."""
    from osdbench.data.datamodule import MotionDataModule

    dm = MotionDataModule(compose(["profile=smoke", f"cache_dir={smoke_cache}"]))
    dm.setup()
    ds = dm.test_set
    assert len(ds.kinds) == len(ds.names) and len(set(ds.kinds)) > 1
    assert ds.kinds == [name.split("@")[0].split("_")[1] for name in ds.names]


def test_summarize_by_kind_against_a_hand_grouping(smoke_cache):
    """The per-kind means are the means of that kind's windows (pandas by hand); no window is counted twice
    or under another kind."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.method.system import OSDSystem
    from osdbench.training.evaluate import evaluate, summarize, summarize_by_kind

    cfg = compose(["profile=smoke", "filter=none", "dynamics=none", f"cache_dir={smoke_cache}"])
    dm = MotionDataModule(cfg)
    dm.setup()
    df, _ = evaluate(OSDSystem.from_config(cfg), dm.test_set, metrics=("mpjpe", "mpjpe_g"))
    assert list(df["kind"]) == dm.test_set.kinds
    by = summarize_by_kind(df)
    assert sum(v["windows"] for v in by.values()) == len(df)
    for kind in set(dm.test_set.kinds):
        rows = [i for i, k in enumerate(dm.test_set.kinds) if k == kind]
        assert by[kind]["windows"] == len(rows)
        assert np.isclose(by[kind]["mpjpe"], df["mpjpe"].to_numpy()[rows].mean())
    kinds = sorted(by)
    assert by[kinds[0]]["mpjpe"] != pytest.approx(by[kinds[1]]["mpjpe"])  # kinds do differ: a swap would show
    assert set(summarize(df)) == {"mpjpe", "mpjpe_g"}  # the label columns are not metrics


def _cfg():
    return OmegaConf.create({"ablation": {"rows": [{"name": "A"}, {"name": "B"}]}})


def _run(seed, kinds, commit="abc"):
    return {"seed": seed, "git_commit": commit,
            "metrics_by_kind": {k: {"windows": w, "mpjpe": a, "mpjpe_g": g} for k, (w, a, g) in kinds.items()}}


RESULTS = {0: [_run(0, {"walk": (4, 10.0, 20.0), "dance": (9, 30.0, 40.0)}), _run(1, {"walk": (4, 12.0, 22.0)})],
           1: [_run(0, {"walk": (4, 11.0, 25.0), "dance": (9, 28.0, 35.0)}), {"seed": 1, "metrics": {}}]}


def test_by_kind_frame_by_hand():
    from osdbench.jobs.by_kind import by_kind_frame

    df = by_kind_frame(_cfg(), RESULTS).set_index(["row", "kind"])
    walk_a = df.loc[("A", "walk")]
    assert walk_a["seeds"] == 2 and walk_a["windows"] == 4
    assert walk_a["mpjpe_mean"] == pytest.approx(11.0) and walk_a["mpjpe_std"] == pytest.approx(1.0)
    assert walk_a["mpjpe_g_mean"] == pytest.approx(21.0)
    assert df.loc[("A", "dance"), "seeds"] == 1 and df.loc[("A", "dance"), "mpjpe_mean"] == pytest.approx(30.0)
    assert df.loc[("B", "walk"), "seeds"] == 1  # the run recorded before metrics_by_kind is left out
    assert by_kind_frame(_cfg(), {0: [{"seed": 0}]}).empty


def test_by_kind_markdown_bolds_the_best_of_each_kind():
    from osdbench.jobs.by_kind import by_kind_frame, to_markdown

    md = to_markdown(by_kind_frame(_cfg(), RESULTS), "Table X", ["A", "B"])
    head = next(line for line in md.splitlines() if line.startswith("| row"))
    assert head == "| row | dance (9 windows) | walk (4 windows) |"  # most windows first
    assert "| A | 30.0 / 40.0 | **11.0 / 21.0** |" in md
    assert "| B | **28.0 / 35.0** | 11.0 / 25.0 |" in md


def test_report_renders_the_per_kind_table(tmp_path):
    from osdbench.cli import main
    from osdbench.jobs.by_kind import by_kind_frame

    rep = tmp_path / "reports"
    rep.mkdir()
    pd.DataFrame({"row": ["TRACE", "OSDCap"], "seeds": "0", "n_params": [0, 10], "dataset": "cmu",
                  "profile": "default", "git_commit": "abc", "mpjpe_mean": [1.0, 2.0],
                  "mpjpe_std": [0.0, 0.0]}).to_csv(rep / "ckf_ratios.csv", index=False)
    cfg = OmegaConf.create({"ablation": {"rows": [{"name": "TRACE"}, {"name": "OSDCap"}]}})
    by_kind_frame(cfg, {0: [_run(0, {"walk": (3, 5.0, 6.0)})], 1: [_run(0, {"walk": (3, 4.0, 7.0)})]}).to_csv(
        rep / "ckf_ratios_by_kind.csv", index=False)
    assert main(["report", "ablation=ckf_ratios", f"reports_dir={rep}", "+plots=false"]) == 0
    md = (rep / "ckf_ratios_by_kind.md").read_text()
    assert "| TRACE | 5.0 / 6.0 |" in md and "| OSDCap | **4.0 / 7.0** |" in md
    (rep / "ckf_ratios_by_kind.csv").write_text("row,kind\nTRACE,walk\n")
    assert main(["report", "ablation=ckf_ratios", f"reports_dir={rep}", "+plots=false"]) == 1
