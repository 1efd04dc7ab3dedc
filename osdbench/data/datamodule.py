"""Lightning data module: sequences -> 25 Hz windows -> train / test loaders."""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Subset

from osdbench.core.skeleton import N_KEYPOINTS

from .datasets import load_dataset, split
from .windows import make_windows, resample

FIELDS = ("q", "keypoints", "observation", "contacts", "valid", "bone_log_scale")


class WindowDataset(Dataset):
    """Windows as float32 tensors; items are dicts with q (W, 67), keypoints (W, 26, 3),
    observation (W, 67), contacts (W, 2), valid (W,) (1 = observed frame), bone_log_scale (26,) (the
    sequence's own skeleton; zeros = the average proxy where ``arrays`` has none) and ``index``. ``draws``
    (N,): which observation draw of its clip each window comes from (0 where the data has one); ``kinds``
    (N,): the kind of motion of its clip (the sequence's ``action``: walk, dance, ...; "?" where none is given)."""

    def __init__(self, arrays: dict[str, np.ndarray], names: list[str], draws: np.ndarray | None = None,
                 kinds: list[str] | None = None):
        arrays = dict(arrays)
        arrays.setdefault("bone_log_scale", np.zeros((len(arrays["q"]), N_KEYPOINTS)))
        self.tensors = {k: torch.as_tensor(arrays[k], dtype=torch.float32) for k in FIELDS}
        self.names = names
        self.draws = np.zeros(len(names), dtype=int) if draws is None else np.asarray(draws, dtype=int)
        self.kinds = ["?"] * len(names) if kinds is None else [str(k) for k in kinds]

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
    return WindowDataset(arr, names, [int(seqs[i].meta.get("draw", 0)) for i in arr["seq_index"]],
                         [str(seqs[i].meta.get("action", "?")) for i in arr["seq_index"]])


def draw_of_epoch(draws: np.ndarray, epoch: int) -> np.ndarray:
    """Indices of the windows an epoch trains on under ``draw_schedule: per_epoch``: those of draw
    ``epoch mod n_draws`` (every clip once per epoch, a fresh realisation of its observation noise each time)."""
    n = int(draws.max()) + 1 if len(draws) else 1
    return np.flatnonzero(draws == epoch % n)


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
                             "evaluate with +eval_only=true a row that has nothing to train (filter=none "
                             "dynamics=none) or whose weights are already trained")
        if self.draw_schedule == "per_epoch":
            epoch = int(self.trainer.current_epoch) if self.trainer is not None else 0
            return self._loader(Subset(self.train_set, draw_of_epoch(self.train_set.draws, epoch).tolist()), True)
        return self._loader(self.train_set, True)

    @property
    def draw_schedule(self) -> str:
        """``dataset.draw_schedule``: ``all`` (every observation draw of every clip in each epoch) or
        ``per_epoch`` (epoch e trains on draw e mod ``train_draws``; the Trainer reloads the loader each epoch)."""
        return str(self.cfg.dataset.get("draw_schedule", "all"))

    def test_dataloader(self):
        return self._loader(self.test_set, False)

    val_dataloader = test_dataloader
