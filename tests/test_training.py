"""Training and evaluation of one row: determinism, outputs on disk, NaN handling, losses."""

import json
import os

import pandas as pd
import pytest
import torch
from omegaconf import OmegaConf

from osdbench.plumbing.config import compose

TINY = ["profile=smoke", "dataset.window=20", "dataset.stride=20", "trainer.limit_train_batches=2"]


def _cfg(tmp, cache, *extra):
    return compose(TINY + [f"runs_dir={tmp}", f"cache_dir={cache}", *extra])


def test_run_is_deterministic_and_writes_results(tmp_path, smoke_cache):
    from osdbench.training.runner import run

    a = run(_cfg(tmp_path / "a", smoke_cache), progress=False, print_table=False)
    b = run(_cfg(tmp_path / "b", smoke_cache), progress=False, print_table=False)
    assert a["metrics"] == b["metrics"]  # bit-identical on CPU with the same seed
    out = tmp_path / "a" / a["name"] / "seed0"
    recorded = json.loads((out / "metrics.json").read_text())
    assert recorded["metrics"] == a["metrics"]
    import numpy

    assert recorded["versions"]["torch"] == torch.__version__ and recorded["versions"]["numpy"] == numpy.__version__
    assert set(recorded["metrics_by_kind"]) == set(pd.read_csv(out / "per_sequence.csv")["kind"])
    per_seq = (out / "per_sequence.csv").read_text().splitlines()
    assert per_seq[0].startswith("window,kind,mpjpe") and len(per_seq) == a["n_test_windows"] + 1
    assert (out / "checkpoints" / "final.ckpt").exists() and (out / "logs" / "metrics.csv").exists()
    # a second run with the same config reuses the trained weights and gives the same numbers
    c = run(_cfg(tmp_path / "a", smoke_cache), progress=False, print_table=False)
    assert c["metrics"] == a["metrics"]


def test_rows_that_train_the_same_thing_share_the_weights(tmp_path, smoke_cache, monkeypatch):
    from osdbench.training import runner

    a = runner.run(_cfg(tmp_path, smoke_cache, "name=table3/osdcap"), progress=False, print_table=False)
    calls, real_train = [], runner.train
    monkeypatch.setattr(runner, "train", lambda *a, **k: calls.append(1) or real_train(*a, **k))
    # another ablation's row with the same training config: no training, the same numbers
    b = runner.run(_cfg(tmp_path, smoke_cache, "name=table5/osdcap"), progress=False, print_table=False)
    assert calls == [] and b["metrics"] == a["metrics"] and b["weights_from"]
    assert b["train_time_s"] == a["train_time_s"]
    # other code (a new commit or other uncommitted changes): trained again, in both places
    monkeypatch.setattr(runner, "code_version", lambda: "0000000")
    runner.run(_cfg(tmp_path, smoke_cache, "name=table5/osdcap"), progress=False, print_table=False)
    runner.run(_cfg(tmp_path, smoke_cache, "name=table4/osdcap"), progress=False, print_table=False)
    assert len(calls) == 1  # table4 then reuses what table5 trained under the new version


def test_eval_only_scores_the_trained_weights_or_refuses(tmp_path, smoke_cache, monkeypatch):
    """``+eval_only=true`` on a row with trained parts: no weights yet -> one line naming the checkpoint and the
    fix (it used to score the untrained loop silently); once trained, the trained weights' numbers, no training."""
    from osdbench.training import runner

    with pytest.raises(runner.CheckpointError, match=r"final\.ckpt: \+eval_only=true.*drop \+eval_only"):
        runner.run(_cfg(tmp_path, smoke_cache, "+eval_only=true"), progress=False, print_table=False)
    trained = runner.run(_cfg(tmp_path, smoke_cache), progress=False, print_table=False)
    calls, real_train = [], runner.train
    monkeypatch.setattr(runner, "train", lambda *a, **k: calls.append(1) or real_train(*a, **k))
    again = runner.run(_cfg(tmp_path, smoke_cache, "+eval_only=true"), progress=False, print_table=False)
    assert calls == [] and again["metrics"] == trained["metrics"]


@pytest.mark.parametrize("damage", ["truncated", "bit_flip"])  # an empty file: tools/fault_matrix.py
def test_a_damaged_checkpoint_is_retrained_never_reused(tmp_path, smoke_cache, monkeypatch, damage):
    """Run folders hold copies, not links, of the shared trained weights; a damaged shared checkpoint is
    found (torch's error or the recorded checksum) and trained again; load_system names a damaged file."""
    from osdbench.training import runner

    a = runner.run(_cfg(tmp_path, smoke_cache, "name=table3/osdcap"), progress=False, print_table=False)
    shared = runner.trained_store(_cfg(tmp_path, smoke_cache), a["config_hash"]) / "final.ckpt"
    own = tmp_path / "table3/osdcap" / "seed0" / "checkpoints" / "final.ckpt"
    assert shared.exists() and os.stat(shared).st_ino != os.stat(own).st_ino  # a copy, not a hard link
    raw = shared.read_bytes()
    mid = len(raw) // 2
    shared.write_bytes({"truncated": raw[:mid], "zero_bytes": b"",
                        "bit_flip": raw[:mid] + bytes([raw[mid] ^ 1]) + raw[mid + 1:]}[damage])
    calls, real_train = [], runner.train
    monkeypatch.setattr(runner, "train", lambda *a, **k: calls.append(1) or real_train(*a, **k))
    b = runner.run(_cfg(tmp_path, smoke_cache, "name=table5/osdcap"), progress=False, print_table=False)
    assert calls == [1] and b["weights_from"] is None and b["metrics"] == a["metrics"]
    assert own.read_bytes() == raw  # the other run's copy was never touched
    runner.read_checkpoint(shared)  # retrained: the shared file is whole again
    own.write_bytes(raw[:100])
    with pytest.raises(runner.CheckpointError, match=r"final.ckpt: damaged checkpoint .* train it again"):
        runner.load_system(own.parent.parent)
    (own.parent.parent / "config.yaml").write_text("dataset: [unclosed\n")
    with pytest.raises(runner.CheckpointError, match=r"config.yaml: not a run config osdbench can build"):
        runner.load_system(own.parent.parent)


def test_sweep_study_changes_with_the_code_version(monkeypatch):
    from osdbench.jobs.sweep import study_name
    from osdbench.training import runner

    cfg = compose(["ablation=ckf_ratios", "profile=smoke"])
    a = study_name(cfg, ["ablation=ckf_ratios", "profile=smoke"])
    monkeypatch.setattr(runner, "code_version", lambda: "0000000")
    assert study_name(cfg, ["ablation=ckf_ratios", "profile=smoke"]) != a


def test_non_learned_rows_do_not_train(tmp_path, smoke_cache):
    from osdbench.training.runner import run

    r = run(_cfg(tmp_path, smoke_cache, "filter=gaussian", "dynamics=none"), progress=False, print_table=False)
    assert r["n_params"] == 0 and r["train_time_s"] == 0.0 and r["online"] is False
    assert not (tmp_path / r["name"] / "seed0" / "checkpoints").exists()


def test_nan_loss_names_step_and_term_and_keeps_checkpoint(tmp_path, smoke_cache, monkeypatch):
    import osdbench.training.lightning_module as lm
    from osdbench.training.runner import run

    real = lm.osdcap_loss

    def poisoned(out, batch, fk, w, dt=1.0, **kw):
        total, terms = real(out, batch, fk, w, dt, **kw)
        terms["contact"] = terms["contact"] * float("nan")
        return total + terms["contact"], terms

    monkeypatch.setattr(lm, "osdcap_loss", poisoned)
    with pytest.raises(lm.NonFiniteLossError, match=r"epoch 0, step 0 .*term 'contact' = nan.*nonfinite.ckpt"):
        run(_cfg(tmp_path, smoke_cache), progress=False, print_table=False)
    assert list(tmp_path.rglob("nonfinite.ckpt"))


@pytest.mark.parametrize("form", ["paper", "authors"])
def test_loss_terms_vanish_for_perfect_prediction(form):
    from osdbench.core.losses import osdcap_loss
    from osdbench.simulators.kinematics import ForwardKinematics

    cfg = compose(["profile=smoke", f"trainer.loss.form={form}"])
    fk = ForwardKinematics()
    q = torch.zeros(2, 6, 67)
    q[..., 66] = 1.0
    q[..., 2] = torch.linspace(0.8, 0.9, 6)
    batch = {"q": q, "keypoints": fk(q), "contacts": torch.zeros(2, 6, 2)}
    out = {"q": q, "q_pred": q, "qdd": torch.zeros(2, 6, 66), "contact_logit": torch.full((2, 6, 2), -30.0),
           "k_diag": torch.zeros(2, 6, 67)}
    total, terms = osdcap_loss(out, batch, fk, cfg.trainer.loss, 0.04, epoch=9, warmup_epochs=1)
    names = {"paper": ("p_filtered", "q_filtered", "p_predicted", "q_predicted", "acc", "vel", "friction"),
             "authors": ("p_filtered", "t_filtered", "p_predicted", "t_predicted", "velocity")}[form]
    assert set(names) <= set(terms)
    for k in names:
        assert terms[k].abs() < 1e-5, k
    assert terms["contact"] < 1e-6


def _standing(b: int, t: int) -> torch.Tensor:
    """(b, t, 67) the rest pose, root 0.9 m up, identity rotation."""
    q = torch.zeros(b, t, 67)
    q[..., 66] = 1.0
    q[..., 2] = 0.9
    return q


def test_authors_loss_hand_case():
    """One frame off by 1 cm in root x for one sample of two: L_t = 0.01 / B, L_p = 0 (root-relative)."""
    from osdbench.core.losses import authors_loss
    from osdbench.simulators.kinematics import ForwardKinematics

    cfg = compose(["profile=smoke"])
    fk = ForwardKinematics()
    q = _standing(2, 4)
    off = q.clone()
    off[0, 2, 0] += 0.01
    batch = {"q": q, "keypoints": fk(q), "contacts": torch.zeros(2, 4, 2)}
    out = {"q": off, "q_pred": q, "contact_logit": torch.full((2, 4, 2), -30.0)}
    total, terms = authors_loss(out, batch, fk, cfg.trainer.loss, epoch=0, warmup_epochs=1)
    assert terms["t_filtered"].item() == pytest.approx(0.01 / 2) and terms["p_filtered"].item() < 1e-6
    # PD-only rows: no prediction terms; the weighted sum is s * (5 L_t + 0.5 BCE + 1.0 L_v)
    expect = 1.6 * (5 * 0.01 / 2 + 0.5 * terms["contact"].item() + 1.0 * terms["velocity"].item())
    assert total.item() == pytest.approx(expect, rel=1e-5) and "t_predicted" not in terms
    # the authors' PD-only term (tracking_t_term: state) covers the whole q: a joint angle off by 0.2 rad counts
    off[1, 3, 10] += 0.2
    w = OmegaConf.merge(cfg.trainer.loss, {"tracking_t_term": "state"})
    _, full = authors_loss(out, batch, fk, w, epoch=0, warmup_epochs=1)
    _, root = authors_loss(out, batch, fk, OmegaConf.merge(cfg.trainer.loss, {"tracking_t_term": "root"}), epoch=0,
                           warmup_epochs=1)
    assert full["t_filtered"].item() == pytest.approx((0.01 + 0.2) / 2)
    assert root["t_filtered"].item() == pytest.approx(0.01 / 2)
    out["k_diag"] = torch.ones(2, 4, 67)  # a fusing row keeps the root term whatever the option says
    fused_terms = authors_loss(out, batch, fk, w, epoch=0, warmup_epochs=1)[1]
    assert fused_terms["t_filtered"].item() == pytest.approx(0.01 / 2)


def test_sequence_weights_make_each_sequence_count_relative_to_its_observation():
    """Two sequences whose observations are 1 and 2 cm off in root x on one frame (keypoints exact
    root-relative): their observation losses are 5 x 0.01 and 5 x 0.02, so the weights are 4/3 and 2/3; a
    perfect observation counts as the floor's share of the batch mean; the total is the weighted sum."""
    from osdbench.core.losses import authors_loss, observation_sequence_weights
    from osdbench.simulators.kinematics import ForwardKinematics

    loss_cfg = OmegaConf.merge(compose(["profile=smoke"]).trainer.loss, {"sequence_weight": "observation"})
    fk = ForwardKinematics()
    q = _standing(2, 4)
    obs = q.clone()
    obs[0, 2, 0] += 0.01
    obs[1, 3, 0] += 0.02
    batch = {"q": q, "keypoints": fk(q), "contacts": torch.zeros(2, 4, 2), "observation": obs}
    weights = observation_sequence_weights(batch, fk, loss_cfg)
    assert weights.tolist() == pytest.approx([4 / 3, 2 / 3], rel=1e-5)
    # the output is the observation: each sequence's weighted translation loss is the same
    out = {"q": obs, "q_pred": q, "contact_logit": torch.full((2, 4, 2), -30.0), "k_diag": torch.ones(2, 4, 67)}
    total, terms = authors_loss(out, batch, fk, loss_cfg, epoch=0, warmup_epochs=1)
    assert terms["t_filtered"].item() == pytest.approx(0.03 / 2)  # reported unweighted
    expect = 1.6 * (5 * (4 / 3 * 0.01 + 2 / 3 * 0.02) / 2 + 0.5 * terms["contact"].item())
    assert total.item() == pytest.approx(expect, rel=1e-4)
    batch["observation"] = q.clone()  # a perfect observation beside a noisy one: the floor, not infinity
    batch["observation"][1, 3, 0] += 0.02
    floor = float(loss_cfg.sequence_weight_floor)
    inv = torch.tensor([1 / (floor * 0.05), 1 / 0.1])
    assert observation_sequence_weights(batch, fk, loss_cfg).tolist() == pytest.approx((inv / inv.mean()).tolist())


def test_load_system_gives_the_runs_tracker(tmp_path, smoke_cache):
    """load_system(run dir) restores the trained weights: its rollout equals the trained module's."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker
    from osdbench.training.lightning_module import OSDModule
    from osdbench.training.runner import load_system, run

    cfg = _cfg(tmp_path, smoke_cache)
    res = run(cfg, progress=False, print_table=False)
    out = tmp_path / res["name"] / "seed0"
    system = load_system(out)
    module = OSDModule(cfg)
    state = torch.load(out / "checkpoints" / "final.ckpt", weights_only=False)["state_dict"]
    module.load_state_dict(state)
    dm = MotionDataModule(cfg)
    dm.setup()
    obs = torch.as_tensor(next(iter(dm.test_dataloader()))["observation"][:2])
    with torch.no_grad():
        ref = module.system.eval().rollout(obs)["q"]
        assert torch.equal(system.rollout(obs)["q"], ref)
        again = OnlineTracker(load_system(out)).system
        assert torch.equal(again.rollout(obs)["q"], ref)
        torch.manual_seed(123)
        fresh = OSDSystem.from_config(cfg).eval()  # freshly initialised, it differs: the weights were really loaded
        assert not torch.equal(fresh.rollout(obs)["q"], ref)
    with pytest.raises(FileNotFoundError, match="config.yaml"):
        load_system(tmp_path / "nowhere")
