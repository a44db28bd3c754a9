"""The contract on disk: splits per sequence and the manifest reader's checks."""

from __future__ import annotations

import json

import pytest

from aquasim.contract.layout import assign_splits, read_manifest
from aquasim.errors import AquaSimError


@pytest.mark.parametrize("n", [1, 2, 3, 7, 20, 100])
def test_splits_are_80_5_15_per_sequence_and_nonempty_from_three(n):
    splits = assign_splits(n, seed=1)
    assert len(splits) == n and splits == assign_splits(n, seed=1)
    counts = {s: splits.count(s) for s in ("train", "val", "test")}
    if n >= 3:
        assert all(counts.values())
    if n == 100:
        assert counts == {"train": 80, "val": 5, "test": 15}


def _manifest(tmp_path, **changes):
    manifest = {
        "format": "aquasim.dataset",
        "version": 1,
        "sequences": [
            {
                "id": "s",
                "files": {"scene": "s/scene.json"},
                "frames": [{"index": 0, "cam0": {"rgb": "s/cam0/rgb/000000.png"}, "cam1": {"rgb": "s/x.png"}}],
            }
        ],
    }
    manifest.update(changes)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    return manifest


@pytest.mark.parametrize("bad_path", ["../outside.png", "/etc/passwd", "s/../../x.png"])
def test_reader_rejects_paths_that_leave_the_root(tmp_path, bad_path):
    manifest = _manifest(tmp_path)
    manifest["sequences"][0]["frames"][0]["cam1"]["rgb"] = bad_path
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(AquaSimError, match="leaves the dataset root"):
        read_manifest(tmp_path)


def test_reader_refuses_unknown_versions_and_formats(tmp_path):
    _manifest(tmp_path, version=2)
    with pytest.raises(AquaSimError, match="version 2 is unknown"):
        read_manifest(tmp_path)
    _manifest(tmp_path, format="something.else")
    with pytest.raises(AquaSimError, match="format"):
        read_manifest(tmp_path)
    _manifest(tmp_path)
    assert read_manifest(tmp_path)["version"] == 1
