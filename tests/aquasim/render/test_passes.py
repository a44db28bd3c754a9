"""Pass decoding: labels from the object index, masks, depth and flow conversions."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.render import passes


def test_labels_refuse_a_filtered_index_pass():
    np.testing.assert_array_equal(passes.labels_from_object_index(np.array([[0.0, 1.0, 7.0]])), [[0, 1, 7]])
    with pytest.raises(ValueError, match="filtered"):
        passes.labels_from_object_index(np.array([[0.0, 1.5]]))


def test_mask_depth_and_flow_conversions():
    labels = np.array([[0, 1, 2, 1]], dtype=np.uint16)
    np.testing.assert_array_equal(passes.virtual_mask(labels), [[0, 255, 0, 255]])
    assert np.isinf(passes.planar_depth(np.array([1e10], np.float32))[0])
    vector = np.zeros((1, 1, 4), np.float32)
    vector[..., 2:] = (2.0, 3.0)
    np.testing.assert_array_equal(passes.forward_flow(vector)[0, 0], [-2.0, 3.0])
