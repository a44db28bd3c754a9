"""Shared settings and fixtures for the marvis tests."""

import pytest
import torch

from marvis.train import TrainConfig, train
from tests.marvis.synthetic_dataset import write_dataset


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """One intra-op thread: the test machines are shared, and a busy second core makes two threads slower than one."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """Four 64x36 sequences of 4 frames in the contract layout: two train, one val, one test."""
    return write_dataset(tmp_path_factory.mktemp("synthetic"))


def tiny_train_config(dataset, out, **changes) -> TrainConfig:
    settings = dict(
        data=(str(dataset),),
        out=str(out),
        epochs=2,
        batch_size=2,
        workers=0,
        threads=1,
        cache_dir=str(out.parent / "feature_cache"),
        progress=False,
    )
    return TrainConfig(**{**settings, **changes})


@pytest.fixture(scope="session")
def trained_run(synthetic_dataset, tmp_path_factory):
    """A real 2-epoch training run on the synthetic dataset: (config, TrainResult)."""
    config = tiny_train_config(synthetic_dataset, tmp_path_factory.mktemp("trained") / "run")
    return config, train(config)
