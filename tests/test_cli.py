"""CLI and config composition from the user's side."""

import subprocess
import sys

import numpy as np
import pytest

from osdbench.cli import main
from osdbench.plumbing.config import ConfigError, compose


def test_help_runs():
    out = subprocess.run([sys.executable, "-m", "osdbench.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "sweep" in out.stdout


def test_config_profile_smoke(capsys):
    assert main(["config", "profile=smoke"]) == 0
    out = capsys.readouterr().out
    assert "profile_name: smoke" in out and "hidden: 32" in out


def test_unknown_filter_lists_choices_and_exits_2(capsys):
    assert main(["config", "filter=nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    for name in ("classical_kf", "gaussian", "kalmannet", "kin_only_kf", "median", "none"):
        assert name in err


def test_unknown_key_lists_valid_keys(capsys):
    assert main(["config", "model.bogus=1"]) == 2
    err = capsys.readouterr().err
    assert "unknown config key 'model.bogus'" in err and "hidden" in err


def test_overrides_apply():
    cfg = compose(["filter=classical_kf", "filter.ratio=10", "dynamics=pd"])
    assert cfg.filter.ratio == 10 and cfg.dynamics.name == "pd" and cfg.dynamics.inertia_bias is False
    assert compose(["dynamics=pd_inertia_bias"]).dynamics.inertia_bias is True


def test_sweep_requires_ablation(capsys):
    assert main(["sweep"]) == 2
    assert "ckf_ratios" in capsys.readouterr().err


def test_character_export(tmp_path, capsys):
    assert main(["character", "export", str(tmp_path / "p.urdf")]) == 0
    assert (tmp_path / "p.urdf").read_text().startswith("<?xml")


def test_bad_override_syntax():
    with pytest.raises(ConfigError) as err:
        compose(["filter=="])
    msg = str(err.value)
    assert "\n" not in msg and "unknown filter '='" in msg and "kalmannet" in msg  # one line, names the fix


def test_bench_quick_writes_a_well_formed_csv(tmp_path):
    import pandas as pd

    out = tmp_path / "bench.csv"
    assert main(["bench", "--quick", "--output", str(out)]) == 0
    df = pd.read_csv(out)
    assert {"name", "size", "batch", "unit", "median", "p95", "cpu", "cores", "torch_threads"} <= set(df.columns)
    assert df["median"].notna().all() and (df["median"] > 0).all()
    names = set(df["name"])
    assert {"online_latency/kalmannet", "train_throughput/osdcap", "priors_M_h/threads1",
            "refine_throughput/default/passes=2"} <= names
    assert 1 in set(df["torch_threads"])  # the one-core latency rows
    net = df[df["name"].str.startswith(("online_latency", "train_throughput"))]
    assert (net["floor_us"] > 0).all() and (net["ratio"] > 0).all() and (net["peak_gflops"] > 0).all()
    # a baseline CSV -> bench.md with both side by side (one part redone, the other rows kept from the first run)
    base = df.copy()
    base["median"] = base["median"] * 2
    base.to_csv(tmp_path / "old.csv", index=False)
    assert main(["bench", "--quick", "--parts", "priors", "--output", str(out),
                 "--baseline", str(tmp_path / "old.csv")]) == 0
    md = (tmp_path / "bench.md").read_text()
    assert "## Against" in md and "speedup" in md


def test_bench_parts_rerun_keeps_the_other_rows(tmp_path):
    import pandas as pd

    out = tmp_path / "bench.csv"
    assert main(["bench", "--quick", "--parts", "priors,eval", "--output", str(out)]) == 0
    first = pd.read_csv(out)
    assert set(first["name"].str.split("/").str[0]) == {"priors_M_h", "eval_throughput"}
    assert main(["bench", "--quick", "--parts", "priors", "--output", str(out)]) == 0
    second = pd.read_csv(out)
    assert len(second) == len(first)  # eval rows kept, priors rows replaced (not duplicated)
    assert second[second["name"].str.startswith("eval")]["median"].tolist() == \
        first[first["name"].str.startswith("eval")]["median"].tolist()
    assert main(["bench", "--quick", "--parts", "nope", "--output", str(out)]) == 1


def test_refine_end_to_end_recording_is_a_continuous_walk_of_h36m_joints():
    """The bench's 1-minute input: Human3.6M-17 joints (the shipped walk's), played forward and back with no
    jump at the turns, standing on the floor."""
    from osdbench.jobs.bench.main import parse_parts
    from osdbench.jobs.bench.refine_e2e import recording

    rec = recording(1500)
    assert rec.shape == (1500, 17, 3) and np.isfinite(rec).all()
    steps = np.linalg.norm(np.diff(rec, axis=0), axis=-1).max(-1)  # the fastest joint's move a frame (m)
    turns = np.flatnonzero(steps == 0)  # played back from where it stopped: the turn repeats a frame
    assert len(turns) >= 4 and np.allclose(np.diff(turns), turns[0] + 1)
    assert steps.max() == steps[: turns[0]].max()  # no move larger than the clip's own (a restart would jump)
    assert -0.05 < rec[..., 2].min() < 0.1 and 1.2 < rec[..., 2].max() < 2.1
    assert "refine_e2e" in parse_parts("refine_e2e", False, False)
    assert "refine_e2e" not in parse_parts(None, False, False)  # a minute a repeat: asked for by name


def test_quantized_linear_formats_equal_a_product_with_the_rounded_weights():
    """Every bench precision format computes W' x + b with W' = the weight as that format rounds it
    (oracle: a float64 product with W'), and W' stays close to W (int8: within half a step per row)."""
    import torch

    from osdbench.jobs.bench.precision import PRECISIONS, quantized_linear

    g = torch.Generator().manual_seed(0)
    w, b, x = torch.randn(24, 40, generator=g), torch.randn(24, generator=g), torch.randn(1, 40, generator=g)
    for fmt in PRECISIONS:
        try:
            apply, rounded = quantized_linear(w, b, fmt)
            y = apply(x)
        except (RuntimeError, NotImplementedError):  # a CPU build without the kernel: bench skips the row
            continue
        ref = (x.double() @ rounded.double().T + b.double()).float()
        tol = 1e-5 if fmt in ("float32", "int8") else 5e-2  # 16-bit formats also round the input
        assert torch.allclose(y, ref, atol=tol, rtol=tol), fmt
        step = {"float32": 0.0, "float16": 2e-3, "bfloat16": 1.6e-2, "int8": 0.5 / 127}[fmt]
        assert ((rounded - w).abs() <= step * w.abs().amax(1, keepdim=True) + 1e-7).all(), fmt


def test_targets_table_reads_the_one_thread_rows():
    import pandas as pd

    from osdbench.jobs.bench.render import targets_table

    df = pd.DataFrame([
        {"name": "online_latency/kalmannet", "size": "paper", "torch_threads": 1, "median": 2.9, "floor_us": 1000.0,
         "cpu": "X"},
        {"name": "online_latency/kalmannet", "size": "paper", "torch_threads": 2, "median": 9.0, "floor_us": 500.0,
         "cpu": "X"},
        {"name": "online_step_part/non_network", "size": "paper", "torch_threads": 1, "median": 1.2,
         "floor_us": float("nan"), "cpu": "X"}])
    t = targets_table(df).set_index(["row", "size"])
    assert t.loc[("online_latency/kalmannet", "paper"), "measured_ms"] == 2.9
    assert bool(t.loc[("online_latency/kalmannet", "paper"), "met"])
    assert t.loc[("online_latency/kalmannet", "paper"), "floor_ms"] == 1.0
    assert not bool(t.loc[("online_step_part/non_network", "paper"), "met"])
