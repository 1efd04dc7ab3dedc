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
    from osdbench.plumbing.config import compose
    from osdbench.data.datamodule import MotionDataModule

    dm = MotionDataModule(compose(["profile=smoke", f"cache_dir={smoke_cache}"]))
    dm.setup()
    return dm.test_set.tensors["observation"]


#: columns of an ablation CSV that are wall times (they differ between otherwise identical runs)
TIMING_COLUMNS = ["train_time_s", "cost_us_per_frame"]
