"""CMU clips: the AMP reader on a fixture the test writes, a shared Hahne clip, the shipped retargeted asset,
its manifest and licences, and the subject splits."""

import copy
import csv
import functools
from pathlib import Path

import numpy as np
import pytest

from osdbench.data import cmu
from osdbench.data import mocap_files as mf
from osdbench.data.conventions import OURS, OURS_FOR_CMU_RIG
from osdbench.data.schema import DataError
from osdbench.plumbing.config import compose

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


def _amp_fixture(path: Path):
    """A 15-body AMP humanoid (poselib layout: z up, facing +x, left = +y), local translations in metres."""
    names = ["pelvis", "torso", "head", "right_upper_arm", "right_lower_arm", "right_hand", "left_upper_arm",
             "left_lower_arm", "left_hand", "right_thigh", "right_shin", "right_foot", "left_thigh", "left_shin",
             "left_foot"]
    parents = np.array([-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13])
    local = np.array([[0, 0, 0], [0, 0, 0.1], [0, 0, 0.45], [0, -0.17, 0.3], [0, 0, -0.28], [0, 0, -0.25],
                      [0, 0.17, 0.3], [0, 0, -0.28], [0, 0, -0.25], [0, -0.09, -0.05], [0, 0, -0.42], [0, 0, -0.4],
                      [0, 0.09, -0.05], [0, 0, -0.42], [0, 0, -0.4]], dtype=np.float64)
    rot = np.zeros((3, 15, 4))
    rot[..., 3] = 1.0
    bend = [0, np.sin(0.2), 0, np.cos(0.2)]  # 0.4 rad about y: the foot swings behind (-x)
    rot[:, 10] = rot[:, 13] = bend
    rot[2, 1] = [np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)]  # frame 2: the torso bends 90 degrees about x
    d = {"rotation": {"arr": rot}, "root_translation": {"arr": np.array([[1.0, 2.0, 0.9]] * 3)},
         "skeleton_tree": {"node_names": names, "parent_indices": {"arr": parents},
                           "local_translation": {"arr": local}}, "is_local": True, "fps": 60}
    np.save(path, d, allow_pickle=True)


def test_amp_reader_hand_case(tmp_path):
    _amp_fixture(tmp_path / "clip.npy")
    clip, fps = mf.read_amp(tmp_path / "clip.npy")
    assert fps == 60 and (clip.rig, clip.units, clip.up) == ("amp", "m", "z") and clip.forward_check > 0.9
    k = {kp: i for i, kp in enumerate(clip.ids)}
    pos = clip.points
    assert np.allclose(pos[0, k[OURS["root"]]], [1, 2, 0.9])
    assert np.allclose(pos[0, k[OURS["thorax"]]], [1, 2, 1.0])  # torso 10 cm above the pelvis
    assert np.allclose(pos[0, k[OURS["neck"]]], [1, 2, 1.45])   # head body: torso + 45 cm
    # torso bent 90 deg about x: (0, 0, 0.45) -> (0, -0.45, 0)
    assert np.allclose(pos[2, k[OURS["neck"]]], [1, 2 - 0.45, 1.0], atol=1e-12)
    knee = pos[0, k[OURS["l_knee"]]]
    assert np.allclose(pos[0, k[OURS["l_ankle"]]], knee + 0.4 * np.array([-np.sin(0.4), 0, -np.cos(0.4)]))


@pytest.mark.skipif(not MOCAP.exists(), reason="shared/data/mocap not present")
def test_hahne_clip_rig_units_and_tpose():
    clip = mf.read_bvh(MOCAP / "bvh" / "cmu_mb2010" / "07_01.bvh")
    assert (clip.rig, clip.units, clip.up, clip.lead_frames) == ("hahne_mb2010", "cmu", "y", 1)
    assert clip.points.shape == (316, len(OURS_FOR_CMU_RIG["hahne_mb2010"]), 3)
    assert 0.8 < clip.points[:, clip.ids.index(OURS["root"]), 2].mean() < 1.1  # metres, z up


def test_walk_speed_and_airborne_hand_cases():
    kp = np.zeros((26, 26, 3))
    kp[:, 0, 0] = 1.2 * np.arange(26) / 25.0  # the root walks 1.2 m/s along x
    assert cmu.walk_speed(kp, 25.0) == pytest.approx(1.2)
    kp[5:20, :, 2] = 0.2                      # 15 frames with every point 20 cm up
    assert cmu.airborne_seconds(kp, 25.0) == pytest.approx(15 / 25)
    kp[7, 3, 2] = 0.0                         # one foot point down at frame 7 breaks the run
    assert cmu.airborne_seconds(kp, 25.0) == pytest.approx(12 / 25)


def _manifest() -> list[dict]:
    with open(cmu.asset_path().parent / cmu.MANIFEST) as f:
        return list(csv.DictReader(f))


def test_shipped_asset_manifest_and_licences():
    path = cmu.asset_path()
    assert path.exists(), "run `osdbench data retarget-cmu` to build the asset"
    assert path.stat().st_size <= 25 * 2**20
    seqs = cmu.load_asset(path)
    rows = _manifest()
    kept = [r for r in rows if not r["status"].startswith("excluded")]
    assert [r["name"] for r in kept] == [s.meta["name"] for s in seqs]
    # what the shipped asset holds (issue 23 asks for >= 30 min and >= 8 kinds: 27.4 min and 7 kinds so far)
    assert len(seqs) >= 100 and sum(s.n_frames for s in seqs) / 25 / 60 >= 27
    assert len({r["kind"] for r in kept}) >= 7 and len({r["subject"] for r in kept if r["subject"].isdigit()}) >= 10
    assert max(float(r["residual_mm"]) for r in kept) <= 30.0
    assert all(r["status"].split(": ", 1)[1] for r in rows if r["status"].startswith("excluded"))  # a reason each
    assert all(r["license"] and r["repo"] and r["commit"] for r in rows)
    for s in seqs[:3]:  # keypoints are the fit's forward kinematics: the foot points sit on the floor
        assert s.fps == 25.0 and np.percentile(s.keypoints[:, [3, 4, 5, 8, 9, 10], 2].min(-1), 5) > -0.03
    notice = (path.parent / "CMU_NOTICE.txt").read_text()
    assert "mocap.cs.cmu.edu" in notice and "NSF EIA-0196217" in notice
    for lic in ("acRNN-LICENSE-MIT.txt", "IsaacGymEnvs-LICENSE-BSD3.txt"):
        assert (path.parent / lic).exists()


_LOAD_ASSET = cmu.load_asset


@functools.lru_cache(maxsize=1)
def _shortest_clip_per_subject() -> tuple:
    """The shipped asset cut to each subject's shortest clip: the split logic meets every subject, and a
    build takes a fraction of the full asset's observation draws."""
    best: dict = {}
    for s in _LOAD_ASSET(cmu.asset_path()):
        u = s.meta["subject"]
        if u not in best or s.n_frames < best[u].n_frames:
            best[u] = s
    return tuple(best.values())


@pytest.fixture
def one_clip_per_subject(monkeypatch):
    """``cmu.cmu`` reads :func:`_shortest_clip_per_subject` (fresh copies: a build writes into its clips)."""
    monkeypatch.setattr(cmu, "load_asset", lambda path: copy.deepcopy(list(_shortest_clip_per_subject())))


def test_subject_splits_are_disjoint_and_validation_leaves_the_test_split_out(one_clip_per_subject):
    seqs = cmu.cmu(compose(["dataset=cmu"]))
    by_split: dict[str, set] = {}
    for s in seqs:
        by_split.setdefault(s.meta["split"], set()).add(s.meta["subject"])
    cfg = compose(["dataset=cmu"]).dataset
    assert by_split["test"] == {str(u) for u in cfg.test_subjects}
    assert not by_split["test"] & by_split["train"] and "val" not in by_split
    val = cmu.cmu(compose(["dataset=cmu", "dataset.evaluate_on=val"]))
    assert {s.meta["subject"] for s in val if s.meta["split"] == "test"} == {str(u) for u in cfg.val_subjects}
    assert not {s.meta["subject"] for s in val} & by_split["test"]
    # a clip's observation does not depend on the split it is in
    first = {s.meta["name"]: s for s in seqs}
    for s in val:
        if s.meta["name"] in first:
            assert np.array_equal(s.observation, first[s.meta["name"]].observation)
    with pytest.raises(DataError, match="val_subjects: .* also in dataset.test_subjects"):
        cmu.cmu(compose(["dataset=cmu", f"dataset.val_subjects=[{cfg.test_subjects[0]}]"]))
    with pytest.raises(DataError, match="unknown subject.*999"):
        cmu.cmu(compose(["dataset=cmu", "dataset.test_subjects=[999]"]))


def test_held_out_clips_override_the_subject_split_with_train_draws(one_clip_per_subject):
    names = [s.meta["name"] for s in _shortest_clip_per_subject()]
    # quoted: Hydra reads 131_01 as the integer 13101
    held = cmu.cmu(compose(["dataset=cmu", f"dataset.test_clips=['{names[0]}']", "dataset.train_draws=2"]))
    assert [s.meta["name"] for s in held if s.meta["split"] == "test"] == [names[0]]
    train = [s for s in held if s.meta["split"] == "train"]
    assert len(train) == 2 * (len(names) - 1)
    a, b = (next(s for s in train if s.meta["name"] == n) for n in (names[1], names[1] + "~1"))
    assert np.array_equal(a.q, b.q) and not np.allclose(a.observation, b.observation)
    with pytest.raises(DataError, match="unknown clip.*07_99"):
        cmu.cmu(compose(["dataset=cmu", "dataset.test_clips=[07_99]"]))


def test_eval_draws_give_each_evaluation_clip_several_noise_draws(one_clip_per_subject):
    seqs = cmu.cmu(compose(["dataset=cmu", "dataset.eval_draws=3"]))
    test = [s for s in seqs if s.meta["split"] == "test"]
    one = [s for s in cmu.cmu(compose(["dataset=cmu"])) if s.meta["split"] == "test"]
    assert len(test) == 3 * len(one) and sorted({s.meta["draw"] for s in test}) == [0, 1, 2]
    first = one[0].meta["name"]
    a, b, c = (next(s for s in test if s.meta["name"] == n) for n in (first, f"{first}~1", f"{first}~2"))
    assert np.array_equal(a.observation, one[0].observation)  # draw 0 is the one-draw observation
    assert np.array_equal(a.q, b.q) and not np.allclose(a.observation, b.observation)
    assert not np.allclose(b.observation, c.observation)
    assert len([s for s in seqs if s.meta["split"] == "train"]) == len(
        [s for s in cmu.cmu(compose(["dataset=cmu"])) if s.meta["split"] == "train"])


def test_each_subject_is_observed_at_its_own_size(monkeypatch, one_clip_per_subject):
    """The cmu observation gets each clip's body size (``depth_scale_gain``: a small subject placed too far
    away), the summed length of its fitted bones over the average proxy's, not the average body's 1.0."""
    from osdbench.core.skeleton import Skeleton
    from osdbench.data import observation as ob
    from osdbench.data.schema import overall_bone_scale

    seen, observe = {}, ob.observe

    def recording(q, rng, fps, cfg, **kw):
        seen[len(seen)] = (q, kw.get("bone_scale", 1.0))  # observe()'s default: the average body
        return observe(q, rng, fps, cfg, **kw)

    monkeypatch.setattr(ob, "observe", recording)
    seqs = cmu.cmu(compose(["dataset=cmu"]))
    assert len(seen) == len(seqs)
    for s in seqs:
        scale = next(b for q, b in seen.values() if q is s.q)
        lengths = np.linalg.norm(Skeleton().offsets * np.exp(s.meta["bone_log_scale"])[:, None], axis=-1)
        assert scale == pytest.approx(lengths.sum() / np.linalg.norm(Skeleton().offsets, axis=-1).sum())
    scales = [b for _, b in seen.values()]
    assert min(scales) < 0.95 and max(scales) > 1.04  # the subjects differ (CMU 1: 0.94, CMU 6: 1.06)
    assert overall_bone_scale({"bone_scale": 0.9}) == pytest.approx(0.9)  # a uniform scale is itself


def test_cmu_dataset_windows(tmp_path, one_clip_per_subject):
    from osdbench.data.datamodule import MotionDataModule

    dm = MotionDataModule(compose(["dataset=cmu", "profile=smoke", f"cache_dir={tmp_path}"]))
    dm.setup()
    for ds in (dm.train_set, dm.test_set):
        t = ds.tensors
        assert len(ds) > 0 and t["observation"].shape[1:] == (int(dm.cfg.dataset.window), 67)
        assert t["bone_log_scale"].shape == (len(ds), 26) and t["bone_log_scale"].abs().sum() > 0


def test_dataset_cache_is_keyed_by_the_asset_content(monkeypatch):
    """A regenerated asset must not be served from the cache built on the old one."""
    from osdbench.data.datasets import cache_path

    cfg = compose(["dataset=cmu"])
    before = cache_path(cfg)
    monkeypatch.setattr(cmu.cmu, "source_digest", lambda: "another asset")
    assert cache_path(cfg) != before


def test_dataset_cache_is_keyed_by_the_observation_rules(monkeypatch):
    """A change to what the observation model draws (its RULES_VERSION) must not be served from the cache
    built by the old rules (a cmu cache from before the scale ambiguity read every subject as average)."""
    from osdbench.data import observation as ob
    from osdbench.data.datasets import cache_path

    for name in ("cmu", "synthetic"):
        cfg = compose([f"dataset={name}"])
        before = cache_path(cfg)
        monkeypatch.setattr(ob, "RULES_VERSION", ob.RULES_VERSION + 1)
        assert cache_path(cfg) != before
        monkeypatch.undo()


def test_a_per_epoch_draw_schedule_trains_each_epoch_on_a_fresh_observation_draw(tmp_path, one_clip_per_subject):
    """``dataset.draw_schedule=per_epoch``: epoch e sees every training clip once, in draw e mod train_draws
    (the windows of draws 0, 1, 0), through a real Lightning fit; ``all`` sees every draw in each epoch."""
    import lightning as L

    from osdbench.data.datamodule import MotionDataModule
    from osdbench.training.lightning_module import OSDModule
    from osdbench.training.runner import train

    class Seen(L.Callback):
        def __init__(self):
            self.by_epoch: dict[int, set] = {}

        def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
            self.by_epoch.setdefault(trainer.current_epoch, set()).update(batch["index"].tolist())

    def fit(schedule):
        cfg = compose(["dataset=cmu", "profile=smoke", "dataset.train_draws=2", f"dataset.draw_schedule={schedule}",
                       "trainer.max_epochs=3", "trainer.milestones=[4]", "trainer.batch_size=64",
                       f"cache_dir={tmp_path}", f"runs_dir={tmp_path}/runs"])
        dm, seen = MotionDataModule(cfg), Seen()
        dm.setup()
        train(cfg, OSDModule(cfg), dm, tmp_path / "runs" / schedule, progress=False, observers=[seen])
        return dm.train_set, seen.by_epoch

    ds, seen = fit("per_epoch")
    draws = {d: set(np.flatnonzero(ds.draws == d).tolist()) for d in (0, 1)}
    assert draws[0] and draws[1] and len(draws[0]) == len(draws[1])
    assert [seen[e] for e in range(3)] == [draws[0], draws[1], draws[0]]
    clip = lambda i: ds.names[i].split("~")[0].split("@")[0]  # noqa: E731
    assert {clip(i) for i in draws[0]} == {clip(i) for i in draws[1]}
    _, seen_all = fit("all")
    assert all(seen_all[e] == draws[0] | draws[1] for e in range(3))


def test_data_show_lists_the_validation_subjects_between_train_and_test(one_clip_per_subject, tmp_path,
                                                                      monkeypatch, capsys):
    """``osdbench data show dataset=cmu``: a column per split, the validation one holding exactly the
    configured validation subjects (whose clips a test-split build leaves out)."""
    from osdbench.jobs.data_commands import show

    monkeypatch.chdir(tmp_path)  # its plot goes to reports/ under the working directory
    cfg = compose(["dataset=cmu", "profile=smoke", f"cache_dir={tmp_path}"])
    assert show(cfg) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split() == ["split", "train", "val", "test"]
    subjects = next(line for line in lines if line.startswith("subjects"))
    val = sorted(str(u) for u in cfg.dataset.val_subjects)
    test = sorted(str(u) for u in cfg.dataset.test_subjects)
    assert " ".join(val) in subjects and " ".join(test) in subjects
