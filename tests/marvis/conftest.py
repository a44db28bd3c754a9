"""Shared settings and fixtures for the marvis tests."""

import pytest
import torch

from marvis.training.train import train
from tests.marvis.helpers import tiny_train_config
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


@pytest.fixture(scope="session")
def trained_run(synthetic_dataset, tmp_path_factory):
    """A real 2-epoch training run on the synthetic dataset: (config, TrainResult)."""
    config = tiny_train_config(synthetic_dataset, tmp_path_factory.mktemp("trained") / "run")
    return config, train(config)
