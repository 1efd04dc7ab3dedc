"""The config schema covers every key: each key of every option of every config group has a typed, ranged
rule (``osdbench/plumbing/config_schema.py``), so a bad value is refused when composing, not after minutes
of work or never."""

import pytest
from omegaconf import DictConfig

from osdbench.plumbing.config import GROUPS, ConfigError, compose, group_options
from osdbench.plumbing.config_schema import RULES, matching


def _leaves(node, path=()):
    for k, v in node.items():
        if isinstance(v, DictConfig) and len(v):
            yield from _leaves(v, path + (str(k),))
        else:
            yield path + (str(k),)


def _covered(cfg) -> set[tuple[str, ...]]:
    """Every key path a rule checks in ``cfg`` (the observation model's keys are all checked as noise scales
    by ``validate``; the component sections' own keys too, by their rules here)."""
    covered = set()
    for rule in RULES:
        for key, _ in matching(cfg, rule.key):
            covered.add(key)
    return covered


def _configs():
    yield "root", compose([])
    for group in GROUPS:
        for option in group_options(group):
            yield f"{group}={option}", compose([f"{group}={option}"])


def _assert_every_key_ruled(configs):
    missing = {}
    for where, cfg in configs:
        covered = _covered(cfg)
        for path in _leaves(cfg):
            dotted = ".".join(path)
            if path[0] == "observation" or any(dotted == c or dotted.startswith(c + ".") for c in covered):
                continue
            missing.setdefault(dotted, where)
    assert not missing, "keys without a schema rule (add one to config_schema.RULES): " + ", ".join(
        f"{k} ({w})" for k, w in sorted(missing.items()))


def test_every_key_of_every_yaml_has_a_rule():
    _assert_every_key_ruled(_configs())


def test_the_completeness_check_can_fail(monkeypatch):
    from osdbench.plumbing import config_schema

    fewer = tuple(r for r in RULES if r.key != "trainer.loss.w_acc")
    monkeypatch.setattr(config_schema, "RULES", fewer)
    monkeypatch.setitem(globals(), "RULES", fewer)
    with pytest.raises(AssertionError, match=r"trainer.loss.w_acc \(root\)"):
        _assert_every_key_ruled([("root", compose([]))])


@pytest.mark.parametrize("override, key", [
    ("observation.dropout_rate=1.5", "observation.dropout_rate"),
    ("model.observation_noise=-1", "model.observation_noise"),
    ("model.complementary_alpha=5", "model.complementary_alpha"), ("seed=-1", "seed"), ("seeds=[-1]", "seeds"),
    ("study=ckf_ratio study.n_trials=0", "study.n_trials"), ("study=ckf_ratio study.n_trials=abc", "study.n_trials"),
    ("study=ckf_ratio study.direction=up", "study.direction"),
    ("dataset=h36m dataset.trace_track=0", "dataset.trace_track"), ("trainer.loss.w_acc=-1", "trainer.loss.w_acc"),
])
def test_keys_the_schema_used_to_let_through(override, key):
    with pytest.raises(ConfigError, match=rf"config key '{key}'"):
        compose(override.split())


def test_a_kept_composition_is_a_fresh_copy_and_follows_edits_and_the_environment(tmp_path, monkeypatch):
    """compose keeps each composition for the process: a caller's change to its copy never reaches the next
    caller, and an edited YAML file or a changed ``OSDBENCH_*`` variable composes again."""
    import os
    import re
    import shutil

    from osdbench.plumbing import config

    folder = tmp_path / "configs"
    shutil.copytree(config.config_dir(), folder)
    monkeypatch.setattr(config, "config_dir", lambda: folder)
    first = compose(["profile=smoke"])
    lr = float(first.trainer.lr)
    first.trainer.lr = 123.0
    assert float(compose(["profile=smoke"]).trainer.lr) == lr
    assert float(compose([]).trainer.lr) == lr  # kept, before the edit
    trainer = folder / "trainer" / "default.yaml"
    trainer.write_text(re.sub(r"(?m)^lr: .*$", "lr: 0.25", trainer.read_text(), count=1))
    stat = trainer.stat()
    os.utime(trainer, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # a later edit on a coarse clock
    assert float(compose([]).trainer.lr) == 0.25
    monkeypatch.setenv("OSDBENCH_CACHE", str(tmp_path / "elsewhere"))
    assert compose([]).cache_dir == str(tmp_path / "elsewhere")
