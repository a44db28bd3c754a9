"""Checkpoints are read weights-only, and anything that is not ours is refused with what it is."""

import pickle

import pytest
import torch

from marvis.errors import MarvisError
from marvis.training.checkpoint import load_model, read_checkpoint, save_checkpoint


class NotAWeight:
    """A pickled object that weights_only loading must refuse to construct."""


def test_a_trained_checkpoint_rebuilds_the_same_network(trained_run):
    _, result = trained_run
    model, settings, payload = load_model(result.last_checkpoint)
    x = torch.rand(1, settings.in_channels, 36, 64)
    with torch.no_grad():
        torch.testing.assert_close(model(x), result.model.eval()(x), atol=0, rtol=0)
    assert payload["epoch"] == 2


def test_another_architecture_or_version_is_refused_naming_it(trained_run, tmp_path):
    _, result = trained_run
    payload = read_checkpoint(result.last_checkpoint)
    for change, message in (({"architecture": "unet"}, "'unet' checkpoint, version 1"), ({"version": 7}, "version 7")):
        path = tmp_path / "other.pt"
        torch.save({**payload, **change}, path)
        with pytest.raises(MarvisError, match=message):
            read_checkpoint(path)


def test_files_that_are_not_marvis_checkpoints_are_refused(tmp_path):
    state_dict = tmp_path / "state_dict.pt"
    torch.save({"conv.weight": torch.zeros(1)}, state_dict)
    with pytest.raises(MarvisError, match="not a marvis checkpoint"):
        read_checkpoint(state_dict)
    pickled = tmp_path / "object.pt"
    torch.save({"format": "marvis.checkpoint", "thing": NotAWeight()}, pickled)
    with pytest.raises(MarvisError, match="not a readable weights-only checkpoint"):
        read_checkpoint(pickled)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(MarvisError, match="not a readable weights-only checkpoint"):
        read_checkpoint(garbage)
    with pytest.raises(MarvisError, match="does not exist"):
        read_checkpoint(tmp_path / "missing.pt")


def test_a_failed_save_leaves_the_previous_checkpoint_and_no_temporary_file(tmp_path):
    path = tmp_path / "last.pt"
    save_checkpoint({"epoch": 1}, path)
    with pytest.raises((AttributeError, pickle.PicklingError), match="pickle"):
        save_checkpoint({"epoch": 2, "cannot be pickled": lambda: None}, path)
    assert torch.load(path, weights_only=True) == {"epoch": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]
