"""Shipped models (``osdbench.method.pretrained``): a model folder loads to the system it was written from,
refine and the online tracker use one with no run folder, and a model that does not fit this code is one line
naming both versions -- never a state-dict traceback."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from osdbench.method import pretrained
from osdbench.method.system import OSDSystem
from osdbench.method.tracker import OnlineTracker
from osdbench.plumbing.config import compose

CARD = {"name": "tiny", "command": "osdbench run profile=smoke"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A model folder of an untrained smoke-size OSDCap (weights perturbed, so loading them is visible)."""
    torch.manual_seed(3)
    cfg = compose(["profile=smoke"])
    system = OSDSystem.from_config(cfg)
    with torch.no_grad():
        for p in system.parameters():
            p.add_(0.01 * torch.randn_like(p))
    out = pretrained.write_model(tmp_path_factory.mktemp("model") / "tiny", system, cfg, CARD)
    return out, system


def _copy(src, dst):
    dst.mkdir()
    for name in (pretrained.CARD, pretrained.CONFIG, pretrained.WEIGHTS):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def test_a_model_folder_loads_to_the_system_it_was_written_from(tiny):
    path, system = tiny
    loaded = pretrained.load_pretrained(path)
    ours, theirs = system.state_dict(), loaded.system.state_dict()
    assert ours.keys() == theirs.keys()
    assert all(torch.equal(ours[k].float(), theirs[k].float()) for k in ours)
    assert loaded.card["command"] == CARD["command"] and loaded.card["format"] == pretrained.FORMAT
    assert loaded.card["osdbench"] and loaded.card["git_commit"]
    assert not loaded.system.training


def test_the_online_tracker_from_a_model_equals_the_offline_rollout(tiny):
    path, _system = tiny
    loaded = pretrained.load_pretrained(path)
    from osdbench.data.synthetic import generate_clip

    q, *_ = generate_clip("walk", np.random.default_rng(0), 1.0, seconds=0.4)
    obs = torch.from_numpy(q[::2]).float()
    tracker = OnlineTracker.from_pretrained(str(path))
    online = torch.stack([tracker.step(o) for o in obs])
    with torch.no_grad():
        offline = loaded.system.rollout(obs[None])["q"][0]
    assert torch.allclose(online, offline, atol=1e-5)


@pytest.mark.parametrize("damage, says", [
    ("config", "size mismatch"),       # the config builds another layout than the weights
    ("weights", "Missing key"),        # a weight the code needs is not in the file
    ("format", "model format 99"),     # written by a newer osdbench
])
def test_a_model_that_does_not_fit_is_one_line_naming_both_versions(tiny, tmp_path, damage, says):
    path, _system = tiny
    bad = _copy(path, tmp_path / "bad")
    card = json.loads((bad / pretrained.CARD).read_text())
    card["osdbench"], card["git_commit"] = "0.0.9", "abc1234"
    (bad / pretrained.CARD).write_text(json.dumps(card))
    if damage == "config":
        cfg = OmegaConf.load(bad / pretrained.CONFIG)
        cfg.model.hidden = 48
        (bad / pretrained.CONFIG).write_text(OmegaConf.to_yaml(cfg))
    elif damage == "weights":
        w = torch.load(bad / pretrained.WEIGHTS, weights_only=True)
        w.pop(sorted(w)[0])
        torch.save(w, bad / pretrained.WEIGHTS)
    else:
        card["format"] = 99
        (bad / pretrained.CARD).write_text(json.dumps(card))
    with pytest.raises(pretrained.PretrainedError) as e:
        pretrained.load_pretrained(bad)
    msg = str(e.value)
    assert "\n" not in msg and says in msg, msg
    assert "osdbench 0.0.9 (commit abc1234)" in msg and pretrained.this_code() in msg, msg
    assert "osdbench run profile=smoke" in msg  # how to get weights that fit


def test_a_name_that_is_no_model_is_one_line():
    with pytest.raises(pretrained.PretrainedError, match="not a shipped model"):
        pretrained.load_pretrained("no-such-model")


def test_refine_and_model_show_use_a_model_folder_from_the_command_line(tiny, tmp_path):
    path, _system = tiny
    from osdbench.data.synthetic import generate_clip

    q, *_ = generate_clip("walk", np.random.default_rng(2), 1.0, seconds=0.6)
    np.savez(tmp_path / "walk.npz", q=q)
    run = [sys.executable, "-m", "osdbench.cli"]
    r = subprocess.run([*run, "refine", str(tmp_path / "walk.npz"), "-o", str(tmp_path / "out"), "--fps", "50",
                        "--model", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "model tiny" in r.stdout and (tmp_path / "out.npz").exists()
    r = subprocess.run([*run, "model", "show", str(path)], capture_output=True, text=True)
    assert r.returncode == 0 and "osdbench run profile=smoke" in r.stdout, r.stderr
    bad = _copy(path, tmp_path / "bad")
    (bad / pretrained.WEIGHTS).write_bytes(b"not a tensor file")
    r = subprocess.run([*run, "refine", str(tmp_path / "walk.npz"), "-o", str(tmp_path / "x"), "--model", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "weights.pt: unreadable weights" in r.stderr, r.stderr


EXAMPLE = "tests/data/cmu_06_01_h36m17.npz"


def test_the_shipped_model_fits_this_code_and_runs_on_the_example(tmp_path):
    """The package's default model loads under this code (a change that breaks its layout fails here, not in a
    user's hands) and refines the README's example (a held-out CMU walk through a per-frame estimator's error
    it was never trained on) as measured in docs/models.md: it halves the input's jitter (acceleration error
    30.4 -> 15.2 mm/frame^2 there) and keeps its joint error near the input's (MPJPE 22.2 -> 24.5 mm: it does
    *not* lower it)."""
    from pathlib import Path

    from osdbench.jobs import refine

    root = Path(__file__).resolve().parents[1]
    assert "default" in pretrained.shipped()
    res = refine.refine("default", root / EXAMPLE, tmp_path / "walk")
    out = np.load(res["npz"])
    truth = np.load(root / EXAMPLE.replace(".npz", "_truth.npz"))["keypoints"][1:]

    def errors(kp):
        kp = kp[1:]  # frame 0 is the loop's start (the benchmark's protocol)
        rel = np.linalg.norm((kp - kp[:, :1]) - (truth - truth[:, :1]), axis=-1).mean()
        acc = lambda p: p[2:] - 2 * p[1:-1] + p[:-2]  # noqa: E731
        jitter = np.linalg.norm(acc(kp - kp[:, :1]) - acc(truth - truth[:, :1]), axis=-1).mean()
        return rel, jitter

    (mpjpe_in, acc_in), (mpjpe_out, acc_out) = errors(out["input_keypoints"]), errors(out["keypoints"])
    assert np.isfinite(out["keypoints"]).all()
    assert acc_out < 0.7 * acc_in, (acc_in, acc_out)
    assert mpjpe_out < 1.2 * mpjpe_in, (mpjpe_in, mpjpe_out)


def _smoke_run(tmp_path, system, cfg):
    """A run folder as ``osdbench run`` leaves it: config, final checkpoint (Lightning's ``state_dict`` under
    ``system.``), metrics with the commit it was trained at."""
    run = tmp_path / "run" / "seed0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    torch.save({"state_dict": {f"system.{k}": v for k, v in system.state_dict().items()}},
               run / "checkpoints" / "final.ckpt")
    (run / "metrics.json").write_text(json.dumps({"git_commit": "abc1234", "metrics": {"mpjpe": {"mean": 50.0}}}))
    return run


def test_export_can_set_a_weightless_loop_rule_and_records_it(tiny, tmp_path):
    """``model export --set model.root_position=observed``: the folder refines by the rule with the run's weights
    unchanged, the card lists it; a key that has weights behind it, or no ``=``, is one line."""
    from osdbench.jobs import model_export

    _path, system = tiny
    run = _smoke_run(tmp_path, system, compose(["profile=smoke"]))
    rules = model_export.parse_rules(["model.root_position=observed"])
    out = model_export.export(run, "osdbench run profile=smoke", name="tiny", out=tmp_path / "m", rules=rules)
    loaded = pretrained.load_pretrained(out)
    assert loaded.system.root_position == "observed" and loaded.card["loop_rules"] == rules
    assert loaded.card["test_metrics"] == {"mpjpe": 50.0}
    ours, theirs = system.state_dict(), loaded.system.state_dict()
    assert all(torch.equal(ours[k].float(), theirs[k].float()) for k in ours)
    plain = pretrained.load_pretrained(model_export.export(run, "osdbench run profile=smoke", out=tmp_path / "p"))
    assert plain.system.root_position == "filtered" and "loop_rules" not in plain.card
    for bad in ("model.hidden=3", "model.root_position"):
        with pytest.raises(ValueError, match="expected KEY=VALUE with KEY one of model.root_position"):
            model_export.parse_rules([bad])
    with pytest.raises(ValueError, match="config key 'model.root_position'"):
        model_export.export(run, "c", out=tmp_path / "q", rules={"model.root_position": "sideways"})
