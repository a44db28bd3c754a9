"""Decoding ahead and writing behind (marvis/deploy/background_io.py): the same frames in the same order, errors
where they happened, the source closed when the stream stops early, and the masks as 0/255 PNGs."""

import threading

import cv2
import numpy as np
import pytest

from marvis.deploy.background_io import MaskWriter, read_ahead
from marvis.errors import MarvisError


def numbered(count: int, fail_at: int | None = None, closed: list | None = None):
    try:
        for index in range(count):
            if index == fail_at:
                raise MarvisError(f"cannot read frame {index}")
            yield np.full((2, 3), index, np.uint8)
    finally:
        if closed is not None:
            closed.append(threading.current_thread().name)


def test_read_ahead_gives_every_frame_in_order_from_another_thread():
    closed = []
    frames = list(read_ahead(numbered(25, closed=closed), depth=3))
    assert [int(frame[0, 0]) for frame in frames] == list(range(25))
    assert closed == ["marvis-read-ahead"]


def test_frames_are_prepared_on_the_reader_thread_in_order():
    prepared_on = set()

    def prepare(frame):
        prepared_on.add(threading.current_thread().name)
        return int(frame[0, 0]) * 10

    assert list(read_ahead(numbered(12), depth=2, prepare=prepare)) == [10 * index for index in range(12)]
    assert prepared_on == {"marvis-read-ahead"}


def test_a_source_error_is_raised_at_its_place_in_the_stream():
    seen = []
    with pytest.raises(MarvisError, match="cannot read frame 7"):
        for frame in read_ahead(numbered(20, fail_at=7)):
            seen.append(int(frame[0, 0]))
    assert seen == list(range(7))


def test_stopping_early_stops_the_reader_and_closes_the_source():
    closed = []
    stream = read_ahead(numbered(10_000, closed=closed), depth=2)
    assert int(next(stream)[0, 0]) == 0
    stream.close()
    assert closed == ["marvis-read-ahead"]
    assert not any(thread.name == "marvis-read-ahead" for thread in threading.enumerate())


def test_the_writer_writes_each_mask_as_a_0_255_png(tmp_path):
    rng = np.random.default_rng(0)
    masks = [rng.random((9, 16)) > 0.5 for _ in range(6)]
    with MaskWriter() as writer:
        for index, mask in enumerate(masks):
            writer.write(tmp_path / "masks" / f"{index:06d}.png", mask)
    for index, mask in enumerate(masks):
        written = cv2.imread(str(tmp_path / "masks" / f"{index:06d}.png"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(written, mask.astype(np.uint8) * 255)
    assert sorted(p.name for p in (tmp_path / "masks").iterdir()) == [f"{i:06d}.png" for i in range(6)]  # no temp


def test_calls_run_on_the_writer_thread_in_the_order_given():
    done = []
    with MaskWriter() as writer:
        for index in range(20):
            writer.submit(lambda i: done.append((i, threading.current_thread().name)), index)
    assert [index for index, _ in done] == list(range(20))
    assert {name.split("_")[0] for _, name in done} == {"marvis-mask-writer"}


def test_a_write_that_fails_is_raised_to_the_caller(tmp_path):
    (tmp_path / "file").write_text("a file, not a folder")
    with pytest.raises(OSError), MaskWriter() as writer:
        writer.write(tmp_path / "file" / "000000.png", np.zeros((4, 4), bool))
