"""CMU clips: readers on fixtures the tests write, and the shipped retargeted asset."""

from pathlib import Path

import numpy as np
import pytest

from osdbench.data import cmu

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


def _amp_fixture(path: Path):
    names = ["pelvis", "torso", "head", "right_upper_arm", "right_lower_arm", "right_hand", "left_upper_arm",
             "left_lower_arm", "left_hand", "right_thigh", "right_shin", "right_foot", "left_thigh", "left_shin",
             "left_foot"]
    parents = np.array([-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13])
    local = np.zeros((15, 3))
    local[:, 2] = 0.1  # every body 10 cm above its parent
    rot = np.zeros((3, 15, 4))
    rot[..., 3] = 1.0
    # frame 1: the root turns 90 degrees about z; frame 2: the torso bends 90 degrees about x
    rot[1, 0] = [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    rot[2, 1] = [np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)]
    d = {"rotation": {"arr": rot}, "root_translation": {"arr": np.array([[1.0, 2.0, 0.9]] * 3)},
         "skeleton_tree": {"node_names": names, "parent_indices": {"arr": parents},
                           "local_translation": {"arr": local}}, "is_local": True, "fps": 60}
    np.save(path, d, allow_pickle=True)


def test_amp_reader_hand_case(tmp_path):
    _amp_fixture(tmp_path / "clip.npy")
    pos, ids, fps = cmu.read_amp_keypoints(tmp_path / "clip.npy")
    assert fps == 60 and pos.shape == (3, len(cmu.AMP), 3)
    k = {kp: i for i, kp in enumerate(ids)}
    assert np.allclose(pos[0, k[0]], [1, 2, 0.9])
    assert np.allclose(pos[0, k[12]], [1, 2, 1.0])  # torso 10 cm above the pelvis
    assert np.allclose(pos[0, k[23]], [1, 2, 1.1])  # head: torso + 10 cm
    # torso bent 90 deg about x: the head goes from +z to rotate (0, 0, 0.1) -> (0, -0.1, 0)
    assert np.allclose(pos[2, k[23]], [1, 2 - 0.1, 1.0], atol=1e-12)


@pytest.mark.skipif(not MOCAP.exists(), reason="shared/data/mocap not present")
def test_bvh_reader_units_and_frame():
    pts, ids, fps = cmu.read_bvh_keypoints(MOCAP / "bvh" / "cmu_mb2010" / "07_01.bvh", drop_first=True)
    assert fps == 120 and pts.shape == (316, len(cmu.BVH_MB2010), 3)
    k = {kp: i for i, kp in enumerate(ids)}
    hip_height = pts[:, k[0], 2].mean()
    assert 0.8 < hip_height < 1.1  # metres, z up
    assert (pts[:, [k[4], k[9]], 2].min()) < 0.1  # toes near the floor


def test_shipped_asset_is_valid_and_residuals_small():
    from osdbench.data.schema import load_sequences

    path = cmu.asset_path()
    assert path.exists(), "run `osdbench data retarget-cmu` to build the asset"
    seqs = load_sequences(path)
    assert len(seqs) == 15
    assert all(s.fps == 25.0 for s in seqs)
    assert max(s.meta["residual_mm"] for s in seqs) <= 25.0
    notice = (path.parent / "CMU_NOTICE.txt").read_text()
    assert "mocap.cs.cmu.edu" in notice and "NSF EIA-0196217" in notice


def test_cmu_dataset_windows(tmp_path):
    from osdbench.plumbing.config import compose
    from osdbench.data.datamodule import MotionDataModule

    dm = MotionDataModule(compose(["dataset=cmu", "profile=smoke", f"cache_dir={tmp_path}"]))
    dm.setup()
    assert dm.train_set is None and len(dm.test_set) > 10


def test_held_out_clips_split_and_keep_the_all_test_observation():
    """dataset.test_clips: the named clips test (with the observation `all` gives them), the rest train,
    each with dataset.train_draws independent draws; an unknown name is a one-line error."""
    from osdbench.plumbing.config import compose
    from osdbench.data.schema import DataError

    everything = {s.meta["name"]: s for s in cmu.cmu(compose(["dataset=cmu"]))}
    held = cmu.cmu(compose(["dataset=cmu", "dataset.test_clips=[07_01,01_01]", "dataset.train_draws=2"]))
    test = {s.meta["name"]: s for s in held if s.meta["split"] == "test"}
    train = [s for s in held if s.meta["split"] == "train"]
    assert set(test) == {"07_01", "01_01"}
    assert len(train) == 2 * 13 and {s.meta["name"] for s in train} >= {"05_14", "05_14~1"}
    for name, s in test.items():
        assert np.array_equal(s.observation, everything[name].observation)
    first, second = (next(s for s in train if s.meta["name"] == n) for n in ("05_14", "05_14~1"))
    assert np.array_equal(first.observation, everything["05_14"].observation)
    assert np.array_equal(first.q, second.q) and not np.allclose(first.observation, second.observation)
    with pytest.raises(DataError, match="unknown clip.*07_99"):
        cmu.cmu(compose(["dataset=cmu", "dataset.test_clips=[07_99]"]))
