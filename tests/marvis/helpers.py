"""Helpers shared by the marvis tests."""

from marvis.training.train import TrainConfig


def tiny_train_config(dataset, out, **changes) -> TrainConfig:
    """A 2-epoch, one-thread, in-process training configuration on a synthetic dataset."""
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
