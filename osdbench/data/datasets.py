"""Dataset sources, registered by name (``configs/dataset/<name>.yaml``).

A source is a function ``(cfg) -> list[Sequence]`` taking the root config; every sequence carries
``meta["split"]`` ("train" or "test"). :func:`load_dataset` adds caching and logging.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from osdbench.plumbing.registry import DATASETS

from . import observation as obs_model
from .schema import DataError, Sequence, load_sequences, save_sequences

log = logging.getLogger("osdbench.data")


def config_hash(*nodes) -> str:
    blob = json.dumps([OmegaConf.to_container(n, resolve=True) if not isinstance(n, dict) else n
                       for n in nodes], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def cache_path(cfg) -> Path:
    """The cache of a built dataset: keyed by its config, the observation model's parameters and rules
    (``RULES_VERSION``), the scored skeleton and, for a
    dataset built from a shipped file (``builder.source_digest``), that file's content (a regenerated asset is
    rebuilt)."""
    digest = getattr(DATASETS.get(cfg.dataset.name), "source_digest", None)
    extra = [{"source": digest()}] if digest is not None else []
    extra.append({"scored_skeleton": obs_model.scored_skeleton(cfg)})
    extra.append({"observation_rules": obs_model.RULES_VERSION})
    return Path(cfg.cache_dir) / f"{cfg.dataset.name}-{config_hash(cfg.dataset, cfg.observation, *extra)}.npz"


@DATASETS.register("synthetic")
def synthetic(cfg) -> list[Sequence]:
    from .synthetic import generate_sequences

    obs_cfg = OmegaConf.to_container(cfg.observation, resolve=True)
    test_subjects = set(int(s) for s in cfg.dataset.test_subjects)

    subject = obs_model.scored_skeleton(cfg) == "subject"

    def observe(q, kp, rng, skeleton, fps):
        q_hat, cam = obs_model.observe(q, rng, fps, obs_cfg, keypoints=kp, bone_scale=skeleton.overall_scale(),
                                       scored_bones=skeleton.offsets if subject else None)
        observe.meta.append(cam)
        return q_hat

    observe.meta = []
    seqs = generate_sequences(cfg.dataset, observe)
    for s, cam in zip(seqs, observe.meta):
        s.valid = cam.pop("valid", None)  # frames the observation model dropped (held last value)
        s.meta.update(cam)
        s.meta["split"] = "test" if s.meta["subject"] in test_subjects else "train"
    return seqs


def load_dataset(cfg, rebuild: bool = False) -> list[Sequence]:
    """Sequences of ``cfg.dataset`` (built and cached under ``cfg.cache_dir`` for generated sources)."""
    name = cfg.dataset.name
    builder = DATASETS.get(name)
    cacheable = getattr(builder, "cacheable", name == "synthetic")
    path = cache_path(cfg)
    if cacheable and path.exists() and not rebuild:
        try:
            return load_sequences(path)
        except DataError as e:
            raise DataError(f"{e} [a damaged cache: rebuild it with +rebuild=true, or delete {path}]") from None
    if cacheable:  # before the build: a cache that cannot be written is one line now, not after minutes
        from osdbench.plumbing.outputs import require_writable

        require_writable(path.parent)
    t0 = time.perf_counter()
    seqs = builder(cfg)
    if cacheable:
        save_sequences(path, seqs)
        log.info("built %s: %d sequences, %d frames in %.1fs -> %s", name, len(seqs),
                 sum(s.n_frames for s in seqs), time.perf_counter() - t0, path)
        # return what the cache holds (float32 on disk): a run that built the cache and a run that read it
        # must see bit-identical data
        return load_sequences(path)
    return seqs


def split(seqs: list[Sequence], which: str) -> list[Sequence]:
    out = [s for s in seqs if s.meta.get("split") == which]
    if not out:
        raise ValueError(f"the dataset has no '{which}' sequences (check the subject split in its config)")
    return out


def summary_counts(seqs: list[Sequence]) -> dict:
    fam: dict[str, int] = {}
    for s in seqs:
        fam[s.meta.get("action", "?")] = fam.get(s.meta.get("action", "?"), 0) + 1
    return {"sequences": len(seqs), "frames": int(np.sum([s.n_frames for s in seqs])), "families": fam}


from . import cmu as _cmu  # noqa: E402,F401  (registers the ``cmu`` source)
from . import fit3d as _fit3d  # noqa: E402,F401  (registers fit3d)
from . import h36m as _h36m  # noqa: E402,F401  (registers h36m)
from . import sportspose as _sportspose  # noqa: E402,F401  (registers sportspose)
