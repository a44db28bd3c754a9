"""Frame decoding and mask writing on threads of their own, so that `marvis predict` runs at the network's speed.

On one 960x540 frame of the shipped model decoding took 2.5 ms of CPU and writing the mask as a PNG 1.9 ms,
against 10.5 ms for flow, LME, INT8 network and mask (2-core Intel Xeon @ 2.60GHz, 2026-12-22): in line, they
add 42 % to each frame's time. OpenCV and torch release the GIL while they work, so a reader thread that keeps a
few frames ahead (and prepares them: decoding and resizing) and a writer thread a few frames behind (finishing
them: the mask at the frame's size, its PNG) overlap them with the flow, LME and network on another core; on one
core they run in turn as before. Errors raised on either thread reach the caller where the frame or mask is used.
"""

import collections
import queue
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from marvis.files import write_bytes

READ_AHEAD = 4  # frames decoded ahead: 4 x 960x540x3 bytes, 6 MB
WRITES_IN_FLIGHT = 2  # masks queued for the writer before the caller waits


def read_ahead(frames: Iterator, depth: int = READ_AHEAD, prepare: Callable | None = None) -> Iterator:
    """The frames of `frames` in order (each passed through `prepare` where given), drawn by a thread of its own up to
    `depth` frames ahead; an exception the source or `prepare` raises is raised here at its place in the stream.
    Closing this iterator stops and closes the source."""
    buffer: queue.Queue = queue.Queue(maxsize=depth)
    stopped, end = threading.Event(), object()

    def put(item) -> bool:
        while not stopped.is_set():
            try:
                buffer.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        try:
            for frame in frames:
                if not put(frame if prepare is None else prepare(frame)):
                    return
            put(end)
        except BaseException as exc:  # handed to the consumer, which raises it
            put(exc)
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    reader = threading.Thread(target=read, name="marvis-read-ahead", daemon=True)
    reader.start()
    try:
        while True:
            item = buffer.get()
            if item is end:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stopped.set()
        reader.join()


def write_png(path: Path, mask: np.ndarray) -> None:
    """An H x W bool mask as a 0/255 PNG, by temporary name and rename."""
    ok, png = cv2.imencode(".png", mask.astype(np.uint8) * 255)
    if not ok:
        raise OSError(f"OpenCV could not encode the mask for {path}")
    write_bytes(path, png.tobytes())


class MaskWriter:
    """Runs calls (writing H x W bool masks as 0/255 PNGs, or whatever finishes a frame) on one thread, in the order
    given, at most WRITES_IN_FLIGHT behind the caller; leaving the `with` block waits for every call and raises the
    first error."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="marvis-mask-writer")
        self._pending: collections.deque[Future] = collections.deque()

    def write(self, path: Path, mask: np.ndarray) -> None:
        self.submit(write_png, path, mask)

    def submit(self, call: Callable, *args) -> None:
        self._pending.append(self._pool.submit(call, *args))
        while len(self._pending) > WRITES_IN_FLIGHT:
            self._pending.popleft().result()

    def __enter__(self) -> "MaskWriter":
        return self

    def __exit__(self, error_type, *_) -> None:
        try:
            while self._pending and error_type is None:  # after an error the caller's is the one to raise
                self._pending.popleft().result()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
