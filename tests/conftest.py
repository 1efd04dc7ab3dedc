import subprocess
import sys

import numpy as np
import pytest
import torch

from osdbench.core import state


def random_q(rng: np.random.Generator, batch: int, angle: float = 1.2) -> np.ndarray:
    """(batch, 67) random configurations: root anywhere, random unit quaternion, joint angles in ±angle."""
    q = np.zeros((batch, state.Q_DIM))
    q[:, state.ROOT_POS] = rng.normal(size=(batch, 3))
    quat = rng.normal(size=(batch, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, state.ROOT_QUAT_XYZ] = quat[:, :3]
    q[:, state.ROOT_QUAT_W] = quat[:, 3:]
    q[:, state.JOINT_ANGLES] = rng.uniform(-angle, angle, (batch, 60))
    return q


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def character():
    from osdbench.simulators.character import Character

    return Character()


@pytest.fixture(autouse=True)
def _torch_seed():
    torch.manual_seed(0)


@pytest.fixture(scope="session")
def smoke_cache(tmp_path_factory):
    """A cache dir holding the smoke-profile synthetic dataset (built once per test session)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="session")
def smoke_windows(smoke_cache):
    """(N, W, 67) test-split observation windows of the smoke dataset."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose

    dm = MotionDataModule(compose(["profile=smoke", f"cache_dir={smoke_cache}"]))
    dm.setup()
    return dm.test_set.tensors["observation"]


#: columns of an ablation CSV that are wall times (they differ between otherwise identical runs)
TIMING_COLUMNS = ["train_time_s", "cost_us_per_frame"]


# a tiny but complete sweep: smoke profile, short windows, two training batches
TINY = ["profile=smoke", "dataset.window=20", "dataset.stride=20", "trainer.limit_train_batches=2"]


def _cli(*args, env=None):
    return [sys.executable, "-m", "osdbench.cli", *args]


def _sweep_args(tmp, extra=(), cache=None):
    """The tiny sweep's command line, writing under ``tmp``; ``cache``: a dataset cache to read (default
    ``tmp/cache``)."""
    return ["sweep", "ablation=ckf_ratios", *TINY, f"runs_dir={tmp}/runs", f"reports_dir={tmp}/reports",
            f"cache_dir={cache or f'{tmp}/cache'}", "--no-progress", *extra]


@pytest.fixture(scope="session")
def uninterrupted(tmp_path_factory):
    """The tiny ckf_ratios sweep run once, start to end, by two worker processes sharing the study (the
    reference of the resume and scale-out tests)."""
    tmp = tmp_path_factory.mktemp("sweep_full")
    out = subprocess.run(_cli(*_sweep_args(tmp, ["n_workers=2"])), capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    return tmp
