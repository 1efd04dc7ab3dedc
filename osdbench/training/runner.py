"""``osdbench run``: train one ablation row if needed, evaluate it on the test split, write results.

Writes ``runs/<name>/seed<k>/``: ``config.yaml``, ``metrics.json`` (mean/std per metric and per kind of
motion, parameter count, training time, config hash, code version, Python's and the libraries' versions),
``per_sequence.csv`` (one row per test window: its name, kind and metrics), CSV
logs and checkpoints. Trained weights are reused when the training config *and* the code version are
unchanged: from the run's own ``checkpoints/final.ckpt``, or from ``runs/trained/`` where another row or
ablation trained the same config (``weights_from`` in ``metrics.json`` says so).
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import pickle
import re
import shutil
import subprocess
import time
import warnings
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from osdbench.data.datamodule import MotionDataModule
from osdbench.data.datasets import config_hash
from osdbench.method.model import count_parameters
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose
from osdbench.plumbing.versions import git_commit, library_versions
from osdbench.training.evaluate import evaluate, summarize, summarize_by_kind
from osdbench.training.lightning_module import NonFiniteLossError, OSDModule

log = logging.getLogger("osdbench.run")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """What results depend on besides the config: :func:`git_commit`, and for a dirty checkout a hash of
    its uncommitted changes (tracked files outside ``reports/``). Trained weights are reused, and a sweep's
    trials resumed, only under the same code version; "unknown" outside a git checkout.

    A sweep pins it for its workers and jobs in ``OSDBENCH_CODE_VERSION`` (they must all name one study)."""
    pinned = os.environ.get("OSDBENCH_CODE_VERSION")
    if pinned:
        return pinned
    commit = git_commit()
    if not commit.endswith("-dirty"):
        return commit
    here = Path(__file__).resolve().parent
    try:
        diff = subprocess.run(["git", "diff", "HEAD", "--", ".", ":(exclude)reports"], capture_output=True,
                              check=True, cwd=here.parent).stdout
    except Exception:  # noqa: BLE001
        return commit
    return f"{commit}-{hashlib.sha256(diff).hexdigest()[:8]}"


def run_dir(cfg) -> Path:
    return Path(cfg.runs_dir) / str(cfg.name) / f"seed{int(cfg.seed)}"


def training_hash(cfg) -> str:
    """Hash of everything that changes the trained weights."""
    return config_hash(cfg.dataset, cfg.observation, cfg.filter, cfg.dynamics, cfg.model, cfg.trainer,
                       cfg.get("character", {}), {"seed": int(cfg.seed)})


def trained_store(cfg, thash: str) -> Path | None:
    """``runs/trained/<training hash>-<code version>/``: the trained weights of one training config under
    one code version, shared by every row of every ablation that trains the same thing (Tables 3, 4 and 5
    all train OSDCap on the default config: it is trained once per seed). None outside a git checkout."""
    version = code_version()
    if version == "unknown":
        return None
    tag = hashlib.sha256(version.encode()).hexdigest()[:8]
    return Path(cfg.runs_dir) / "trained" / f"{thash}-{tag}"


def _copy(src: Path, dst: Path) -> None:
    """dst becomes a copy of src, atomically. A copy, never a hard link: one damaged file must not break
    every run folder that reuses the same weights."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


class CheckpointError(ValueError):
    """A checkpoint cannot be read, or does not fit its config; the message names the file and the fix."""


def _reason(e: Exception, limit: int = 160) -> str:
    """The first line of an exception's message (its type when it has none), for a one-line error."""
    return str(e).splitlines()[0][:limit] if str(e) else type(e).__name__


def _bad_run_config(cfg_path: Path, reason: str) -> CheckpointError:
    return CheckpointError(f"{cfg_path}: not a run config osdbench can build ({reason}); use the config.yaml "
                           "`osdbench run` wrote there, or train the row again")


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_checkpoint(path: Path, sha256: str | None = None) -> dict:
    """The ``state_dict`` of a Lightning checkpoint; :class:`CheckpointError` when the file is damaged
    (unreadable, truncated, not a checkpoint, or not the file whose ``sha256`` was recorded)."""
    fix = "delete it and run `osdbench run` with the same overrides to train it again"
    if sha256 is not None and file_sha256(path) != sha256:
        raise CheckpointError(f"{path}: damaged checkpoint (its checksum differs from the one recorded when it "
                              f"was written); {fix}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)  # tensors and plain values only: no code
        return ckpt["state_dict"]
    except pickle.UnpicklingError as e:
        refused = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        if refused is None:
            raise CheckpointError(f"{path}: damaged checkpoint ({_reason(e, 120)}); {fix}") from None
        raise CheckpointError(f"{path}: holds a pickled {refused.group(1)}, which osdbench does not load (a checkpoint "
                              f"is read as tensors and plain values only: a pickle can run code); {fix}") from None
    except Exception as e:  # noqa: BLE001 - any failure to read it means the file is not a usable checkpoint
        raise CheckpointError(f"{path}: damaged checkpoint ({_reason(e, 120)}); {fix}") from None


def _usable(path: Path, meta: dict) -> bool:
    """Whether a recorded checkpoint can be reused: present and intact (a damaged one is logged and removed,
    so it is trained again rather than reused)."""
    if not path.exists():
        return False
    try:
        read_checkpoint(path, meta.get("ckpt_sha256"))
    except CheckpointError as e:
        log.warning("%s; training it again", e)
        path.unlink(missing_ok=True)
        return False
    return True


#: logger= -> (the package its Lightning logger needs, the extra that installs it)
LOGGERS = {"csv": (None, None), "tensorboard": ("tensorboard", "tracking"), "mlflow": ("mlflow", "tracking")}


def make_logger(cfg, out: Path):
    """The Lightning logger of ``cfg.logger``: ``csv`` -> ``<run>/logs/metrics.csv``; ``tensorboard`` ->
    event files in ``<run>/tensorboard/`` (``tensorboard --logdir runs``); ``mlflow`` -> :func:`mlflow_uri`
    (experiment = the run's name, run = seed<k>). A missing package is one line naming the extra to install."""
    import importlib.util

    from osdbench.plumbing.config import ConfigError

    kind = str(cfg.logger)
    if kind not in LOGGERS:
        raise ConfigError(f"logger must be one of {', '.join(LOGGERS)}, got {kind!r}")
    package, extra = LOGGERS[kind]
    if package and importlib.util.find_spec(package) is None:
        raise ConfigError(f'logger={kind} needs the {package} package: pip install -e ".[{extra}]"')
    from lightning.pytorch import loggers

    if kind == "tensorboard":
        return loggers.TensorBoardLogger(str(out), name="tensorboard", version="", default_hp_metric=False)
    if kind == "mlflow":
        return loggers.MLFlowLogger(experiment_name=str(cfg.name), run_name=f"seed{int(cfg.seed)}",
                                    tracking_uri=mlflow_uri(cfg))
    return loggers.CSVLogger(str(out), name="logs", version="")


def mlflow_uri(cfg) -> str:
    """MLflow's tracking store for ``logger=mlflow``: ``sqlite:///<runs_dir>/mlflow.db`` (MLflow 3 has put its
    file store in maintenance mode), viewed with ``mlflow ui --backend-store-uri sqlite:///runs/mlflow.db``."""
    Path(cfg.runs_dir).mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{(Path(cfg.runs_dir) / 'mlflow.db').resolve()}"


def resolve_threads(cfg) -> int:
    """``threads``: auto = 1 (one frame of the loop is hundreds of small ops: a second thread only adds
    synchronisation -- measured in the README's Performance section), or the integer given."""
    n = cfg.threads
    return 1 if str(n) == "auto" else int(n)


def resolve_device(cfg) -> str:
    """The device to train on; ValueError (one line) for device=cuda on a machine without one."""
    dev = str(cfg.device)
    if dev == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if dev == "cuda" and not torch.cuda.is_available():
        raise ValueError("device=cuda but no CUDA device is available; use device=cpu or device=auto")
    return dev


def _checkpoint_io():
    """Lightning's checkpoint writer through :func:`osdbench.plumbing.outputs.atomic_write`: a full disk or an
    unwritable folder leaves no truncated ``.ckpt`` and gives one line naming the path."""
    from lightning.pytorch.plugins.io import TorchCheckpointIO

    class AtomicCheckpointIO(TorchCheckpointIO):
        def save_checkpoint(self, checkpoint, path, storage_options=None):
            outputs.atomic_write(path, lambda tmp: torch.save(checkpoint, tmp))

    return AtomicCheckpointIO()


def train(cfg, module: OSDModule, dm: MotionDataModule, out: Path, progress: bool = True,
          callbacks: list | None = None, observers: list | None = None) -> float:
    """Fit with Lightning; returns the training wall time in seconds. ``callbacks`` may steer training
    (pruning: they turn validation on); ``observers`` only watch it (progress reports)."""
    import lightning as L
    from lightning.pytorch.callbacks import ModelCheckpoint

    for name in ("lightning.pytorch", "lightning.fabric", "lightning.pytorch.utilities.rank_zero"):
        logging.getLogger(name).setLevel(logging.WARNING)  # Lightning resets these to INFO on import
    t = cfg.trainer
    ckpt_dir = out / "checkpoints"
    ckpt_cb = [ModelCheckpoint(dirpath=ckpt_dir, filename="epoch{epoch}", save_last=True,
                                 auto_insert_metric_name=False)]
    callbacks_extra = list(callbacks or [])
    callbacks = ckpt_cb + callbacks_extra + list(observers or [])
    validate = bool(t.get("validate", False)) or bool(callbacks_extra)
    dev = resolve_device(cfg)
    trainer = L.Trainer(
        max_epochs=int(t.max_epochs), accelerator="gpu" if dev == "cuda" else "cpu", devices=1,
        gradient_clip_val=float(t.grad_clip) if module.automatic_optimization else None,  # else the module clips
        deterministic=bool(t.deterministic),
        logger=make_logger(cfg, out), callbacks=callbacks,
        enable_progress_bar=progress, log_every_n_steps=int(t.log_every_n_steps),
        limit_train_batches=t.limit_train_batches, num_sanity_val_steps=0,
        limit_val_batches=1.0 if validate else 0,
        enable_model_summary=False, plugins=[_checkpoint_io()],
        reload_dataloaders_every_n_epochs=1 if dm.draw_schedule == "per_epoch" else 0,
    )
    last = ckpt_dir / "last.ckpt"
    if last.exists() and not _usable(last, {}):  # a damaged resume point: train from the start instead
        log.warning("%s was damaged; training from the first epoch", last)
    t0 = time.perf_counter()
    try:
        trainer.fit(module, datamodule=dm, ckpt_path=str(last) if last.exists() else None,
                    weights_only=True)
    except SystemExit:
        # Lightning turns Ctrl-C into sys.exit(1) and ignores SIGINT from then on: restore both, so the
        # CLI prints "interrupted ... run the same command again to resume" and exits 130
        if trainer.interrupted:
            import signal

            signal.signal(signal.SIGINT, signal.default_int_handler)
            raise KeyboardInterrupt from None
        raise
    except NonFiniteLossError as e:
        path = ckpt_dir / "nonfinite.ckpt"
        trainer.save_checkpoint(str(path))
        raise NonFiniteLossError(f"{e}; checkpoint kept at {path}") from None
    elapsed = time.perf_counter() - t0
    trainer.save_checkpoint(str(ckpt_dir / "final.ckpt"))
    return elapsed


def run(cfg, progress: bool = True, print_table: bool = True, callbacks: list | None = None,
        on_progress=None) -> dict:
    """Train (when the row has learnable parts and no matching checkpoint) and evaluate one row.

    ``on_progress(dict)``, when given, hears the training's epoch and step (:class:`osdbench.plumbing.progress.
    TrialProgress`) and ``{"phase": "evaluating"}`` before the evaluation."""
    import lightning as L

    warnings.filterwarnings("ignore", ".*does not have many workers.*")
    warnings.filterwarnings("ignore", ".*LeafSpec.*")
    resolve_device(cfg)  # device=cuda without a GPU is refused before anything, reused weights or not
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    out = outputs.require_writable(run_dir(cfg))  # one line naming the folder when runs_dir cannot hold it
    outputs.write_text(out / "config.yaml", OmegaConf.to_yaml(cfg))
    dm = MotionDataModule(cfg)
    dm.setup()
    module = OSDModule(cfg)
    n_params = count_parameters(module.system)
    thash = training_hash(cfg)
    final = out / "checkpoints" / "final.ckpt"
    meta_path = out / "train.json"
    train_time = 0.0
    version = code_version()
    reused_from = None
    if module.system.trainable:
        prev = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        same = prev.get("hash") == thash and prev.get("code_version") == version
        store = trained_store(cfg, thash)
        shared = store / "final.ckpt" if store is not None else None
        own = same and _usable(final, prev)
        if not own and shared is not None and not callbacks:
            shared_meta = json.loads((store / "train.json").read_text()) if (store / "train.json").exists() else {}
            if _usable(shared, shared_meta):
                _copy(shared, final)  # another row (or ablation) trained exactly this already
                outputs.write_text(meta_path, json.dumps(shared_meta))
                prev, reused_from, own = shared_meta, str(store), True
        if own:
            module.load_state_dict(read_checkpoint(final))
            train_time = float(prev.get("train_time_s", 0.0))
            log.info("reusing trained weights %s", reused_from or final)
        elif bool(cfg.get("eval_only", False)):
            # (before: eval_only skipped the weights too and scored the untrained loop without a word)
            raise CheckpointError(f"{final}: +eval_only=true, but row {cfg.name} has trained parts and no weights "
                                  "trained for this config and code version; drop +eval_only to train it")
        else:
            if not same and (out / "checkpoints").exists():
                for f in (out / "checkpoints").glob("*.ckpt"):
                    f.unlink()  # stale checkpoints of another config or code version must not be resumed
            observers = []
            if on_progress is not None:
                from osdbench.plumbing.progress import TrialProgress

                observers.append(TrialProgress(on_progress))
            train_time = train(cfg, module, dm, out, progress, callbacks, observers)
            meta = {"hash": thash, "code_version": version, "train_time_s": train_time,
                    "ckpt_sha256": file_sha256(final)}
            outputs.write_text(meta_path, json.dumps(meta))
            if shared is not None:
                _copy(final, shared)
                outputs.write_text(store / "train.json", json.dumps(meta))
    module.system.to("cpu")
    if on_progress is not None:
        on_progress({"phase": "evaluating"})
    test_set, eval_name = dm.test_set, str(cfg.dataset.name)
    if cfg.get("eval_dataset"):  # e.g. train on synthetic, evaluate on the real CMU clips (out of domain)
        eval_name = str(cfg.eval_dataset)
        ecfg = cfg.copy()
        ecfg.dataset = compose([f"dataset={eval_name}", f"profile={cfg.get('profile_name', 'default')}"]).dataset
        edm = MotionDataModule(ecfg)
        edm.setup()
        test_set = edm.test_set
    t0 = time.perf_counter()
    df, _ = evaluate(module.system, test_set, batch_size=int(cfg.trainer.batch_size),
                     from_frame=int(cfg.eval_from_frame))
    eval_time = time.perf_counter() - t0
    summary = summarize(df)
    result = {
        "name": str(cfg.name), "seed": int(cfg.seed), "dataset": eval_name, "train_dataset": str(cfg.dataset.name),
        "profile": str(cfg.get("profile_name", "?")), "filter": str(cfg.filter.name),
        "dynamics": str(cfg.dynamics.name), "online": bool(module.system.online), "n_params": n_params,
        "train_time_s": train_time, "eval_time_s": eval_time, "n_test_windows": len(df),
        "metrics": summary, "metrics_by_kind": summarize_by_kind(df), "config_hash": thash, "git_commit": git_commit(),
        "code_version": version, "weights_from": reused_from, "versions": library_versions(),
    }
    outputs.write_table(df, out / "per_sequence.csv", index=False)
    outputs.write_text(out / "metrics.json", json.dumps(result, indent=2))
    if print_table:
        print(format_result(result))
    return result


def run_config(run: str | Path):
    """The ``config.yaml`` of a run directory; one line naming the file when it is missing or not YAML."""
    cfg_path = Path(run) / "config.yaml"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{cfg_path}: no run config here; pass a runs/<name>/seed<k>/ directory "
                                "written by `osdbench run` or `osdbench sweep`")
    try:
        cfg = OmegaConf.load(cfg_path)
    except Exception as e:  # noqa: BLE001 - yaml's scanner and parser errors, a binary file, ...
        raise _bad_run_config(cfg_path, _reason(e)) from None
    if not isinstance(cfg, DictConfig):
        raise _bad_run_config(cfg_path, "not a mapping")
    return cfg


def load_system(run: str | Path, compile: bool = False):
    """The trained ``OSDSystem`` of a run directory (``runs/<name>/seed<k>/``), in eval mode, on the CPU.

    Built from the run's ``config.yaml`` and ``checkpoints/final.ckpt``; ``compile=True`` sets the
    ``compile`` option (torch.compile of the loop step). For frame-by-frame use wrap it in
    ``osdbench.method.tracker.OnlineTracker``.
    """
    from osdbench.method.system import OSDSystem

    run = Path(run)
    cfg_path, ckpt = run / "config.yaml", run / "checkpoints" / "final.ckpt"
    cfg = run_config(run)
    try:
        cfg.compile = bool(compile)
        system = OSDSystem.from_config(cfg)
    except Exception as e:  # noqa: BLE001 - not a config this version can build
        raise _bad_run_config(cfg_path, _reason(e)) from None
    if system.trainable:
        if not ckpt.exists():
            raise FileNotFoundError(f"{ckpt}: this row has trained parts but no final checkpoint; run "
                                    "`osdbench run` with the same overrides to train it")
        meta_path = run / "train.json"
        try:
            meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        except json.JSONDecodeError:
            meta = {}
        state = read_checkpoint(ckpt, meta.get("ckpt_sha256"))
        try:
            system.load_state_dict({k.removeprefix("system."): v for k, v in state.items()})
        except RuntimeError as e:
            first = str(e).splitlines()[1].strip() if len(str(e).splitlines()) > 1 else str(e)[:160]
            raise CheckpointError(f"{ckpt}: the weights do not match {cfg_path} ({first}); keep the config.yaml "
                                  "that was trained with them, or train the row again") from None
    return system.eval()


def format_result(result: dict) -> str:
    m = result["metrics"]
    head = (f"{result['name']} (seed {result['seed']}, {result['dataset']}, profile {result['profile']}, "
            f"{result['n_params']:,} params, train {result['train_time_s']:.0f}s, "
            f"{result['n_test_windows']} test windows)")
    lines = [head, f"{'metric':<10} {'mean':>10} {'std':>10}"]
    for k, v in m.items():
        lines.append(f"{k:<10} {v['mean']:>10.2f} {v['std']:>10.2f}")
    return "\n".join(lines)
