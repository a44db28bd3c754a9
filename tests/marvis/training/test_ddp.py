"""DistributedDataParallel on two CPU processes (gloo): both ranks end with the same model and metrics.

The processes get the same environment torchrun gives its workers (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT) and call the training function as `torchrun ... marvis train` would.
"""

import os
import socket
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from marvis.training.checkpoint import read_checkpoint
from marvis.training.train import train
from tests.marvis.helpers import tiny_train_config

WORLD_SIZE = 2


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def train_rank(rank: int, port: int, dataset: str, out: str, results: str) -> None:
    os.environ.update(
        RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(WORLD_SIZE), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    torch.set_num_threads(1)
    result = train(tiny_train_config(Path(dataset), Path(out), epochs=2, batch_size=1))
    torch.save({"model": result.model.state_dict(), "history": result.history}, f"{results}/rank{rank}.pt")


def test_two_gloo_ranks_agree_on_weights_and_metrics(synthetic_dataset, tmp_path):
    mp.spawn(
        train_rank,
        args=(free_port(), str(synthetic_dataset), str(tmp_path / "run"), str(tmp_path)),
        nprocs=WORLD_SIZE,
        join=True,
    )
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD_SIZE)]
    checkpoint = read_checkpoint(tmp_path / "run" / "last.pt")
    for name, value in ranks[0]["model"].items():
        assert torch.equal(value, ranks[1]["model"][name]), f"ranks disagree on {name}"
        assert torch.equal(value, checkpoint["model"][name]), f"checkpoint differs on {name}"
    shared = ("lr", "val_loss", "val_iou", "val_f1", "val_precision", "val_recall")
    for a, b in zip(ranks[0]["history"], ranks[1]["history"], strict=True):
        # Validation is sharded and its counts summed, so every rank reports the whole split's numbers ...
        assert {k: b[k] for k in shared} == pytest.approx({k: a[k] for k in shared}, rel=0, abs=0, nan_ok=True)
        # ... while the training loss is each rank's own, over its own half of the shuffled samples.
        assert a["train_loss"] != b["train_loss"]
    assert checkpoint["history"][-1]["val_iou"] == pytest.approx(ranks[0]["history"][-1]["val_iou"], nan_ok=True)
