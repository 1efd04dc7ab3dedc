"""Lightning data module: sequences -> 25 Hz windows -> train / test loaders."""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from osdbench.core.skeleton import N_KEYPOINTS

from .datasets import load_dataset, split
from .windows import make_windows, resample

FIELDS = ("q", "keypoints", "observation", "contacts", "valid", "bone_log_scale")


class WindowDataset(Dataset):
    """Windows as float32 tensors; items are dicts with q (W, 67), keypoints (W, 26, 3),
    observation (W, 67), contacts (W, 2), valid (W,) (1 = observed frame), bone_log_scale (26,) (the
    sequence's own skeleton; zeros = the average proxy where ``arrays`` has none) and ``index``."""

    def __init__(self, arrays: dict[str, np.ndarray], names: list[str]):
        arrays = dict(arrays)
        arrays.setdefault("bone_log_scale", np.zeros((len(arrays["q"]), N_KEYPOINTS)))
        self.tensors = {k: torch.as_tensor(arrays[k], dtype=torch.float32) for k in FIELDS}
        self.names = names

    def __len__(self):
        return self.tensors["q"].shape[0]

    def __getitem__(self, i):
        item = {k: v[i] for k, v in self.tensors.items()}
        item["index"] = i
        return item


def windows_for(seqs, cfg) -> WindowDataset:
    seqs = [resample(s, float(cfg.dataset.fps)) for s in seqs]
    arr = make_windows(seqs, int(cfg.dataset.window), int(cfg.dataset.stride), str(cfg.dataset.align))
    names = [f"{seqs[i].meta.get('name', i)}@{st}" for i, st in zip(arr["seq_index"], arr["start"])]
    return WindowDataset(arr, names)


class MotionDataModule(L.LightningDataModule):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.train_set: WindowDataset | None = None
        self.test_set: WindowDataset | None = None

    def setup(self, stage: str | None = None):
        if self.test_set is not None:
            return
        seqs = load_dataset(self.cfg)
        has_train = any(s.meta.get("split") == "train" for s in seqs)
        self.train_set = windows_for(split(seqs, "train"), self.cfg) if has_train else None
        self.test_set = windows_for(split(seqs, "test"), self.cfg)

    def _loader(self, ds, shuffle):
        g = torch.Generator()
        g.manual_seed(int(self.cfg.seed))
        return DataLoader(ds, batch_size=int(self.cfg.trainer.batch_size), shuffle=shuffle, generator=g,
                          num_workers=int(self.cfg.trainer.num_workers), drop_last=False)

    def train_dataloader(self):
        if self.train_set is None:
            raise ValueError(f"dataset {self.cfg.dataset.name!r} has no training split; train on another "
                             f"dataset and evaluate on this one with eval_dataset={self.cfg.dataset.name}, or "
                             "evaluate a row without training with +eval_only=true")
        return self._loader(self.train_set, True)

    def test_dataloader(self):
        return self._loader(self.test_set, False)

    val_dataloader = test_dataloader
