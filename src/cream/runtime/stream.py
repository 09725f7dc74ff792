"""Camera to depth as a pipeline: a reader (decode), the network and a writer (colourise or encode, write) on
threads of their own, joined by bounded queues, so decoding and writing overlap inference and a backend with
several frames in flight (the _stream ones) keeps them all busy. Frames carry sequence numbers and reach the
writer in order. A live source (`realtime`) never falls behind: when the network's queue is full the reader
drops the oldest frame waiting there (the freshest is the one worth predicting) and counts it; otherwise the
reader waits. An exception in any stage stops the other two and is raised again, as it was, in the caller.

run_frames(pipeline=False) runs the same three stages one after another on the caller's thread. Both report
the same figures (cream.runtime.timing.StageTally): end-to-end fps, per-frame latency from a frame's arrival
(read complete) to its depth written, the network's own fps in the same run, the per-stage cost and the
frames dropped.
"""

from __future__ import annotations

import itertools
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import AbstractContextManager, closing
from dataclasses import dataclass
from typing import Any

import numpy as np

from cream.runtime.backends import Pending
from cream.runtime.timing import StageTally

__all__ = ["THREADS", "StreamFrame", "run_frames"]

THREADS = ("cream-reader", "cream-network", "cream-writer")  # the stages' thread names
POLL_S = 0.05  # how often a stage waiting on a queue looks whether another stage failed
END = object()  # after the last frame, through both queues


@dataclass(slots=True, kw_only=True)
class StreamFrame:
    """One frame on its way: `meta` is the source's own record of it (a path, a stamp), `arrival` the
    perf_counter when it was read (a paced source: when it was due, if it was read before that)."""

    seq: int
    rgb: np.ndarray
    meta: Any
    arrival: float
    depth: np.ndarray | None = None
    fps: float = 0.0  # set just before it is written: frames written, this one included, per second so far


class _Stopped(Exception):
    """Another stage failed: leave quietly (its exception is the one raised)."""


Source = Iterable[tuple[np.ndarray, Any, float | None]]  # (RGB, meta, seconds into the recording or None)
Write = Callable[[StreamFrame], None]
Sink = Callable[[], AbstractContextManager[Write]]  # opened and closed on the thread that writes


def run_frames(
    *,
    frames: Source,
    predictor: Callable[..., np.ndarray],
    sink: Sink,
    pipeline: bool = True,
    realtime: bool = False,
    at_network: bool = False,
    queue_size: int = 2,
) -> dict[str, Any]:
    """Depth for every frame of `frames`, each handed (frame.depth set) to the function that `sink()`'s
    context gives, in the source's order; the context ends with the exception that stopped the run, if any,
    so the output can be removed (the source is iterated, and the sink opened, on one thread each: an
    sqlite3 bag must stay on the thread that opened it).

    predictor: a DepthPredictor, or any `f(rgb, at_network=...) -> depth` (one frame at a time); its
    `start` and `frames_in_flight`, where it has them, keep several frames in the network. realtime: pace a
    recording by its frames' times and drop rather than wait (pipeline only). The first frame builds the
    backend before the clock starts. Returns the report (frames, dropped, end_to_end_fps, network_fps,
    latency_ms p50/p99/max, ms_per_frame decode/network/write, in_flight)."""
    if realtime and not pipeline:
        raise ValueError("realtime needs the pipeline: the synchronous path cannot drop frames")
    tally = StageTally()
    stages = _Pipeline if pipeline else _Inline
    stages(tally=tally, predictor=predictor, sink=sink, at_network=at_network).go(
        iter(frames), realtime=realtime, queue_size=queue_size
    )
    return tally.report(pipeline=pipeline, realtime=realtime)


class _Stages:
    def __init__(self, *, tally: StageTally, predictor: Any, sink: Sink, at_network: bool) -> None:
        self.tally, self.sink, self.predictor, self.at_network = tally, sink, predictor, at_network
        start = getattr(predictor, "start", None)
        if start is not None:
            self.start = lambda rgb: start(rgb, at_network=at_network)
        else:  # a plain callable: one frame at a time
            self.start = lambda rgb: _ready(predictor(rgb, at_network=at_network))

    def warm(self, frame: StreamFrame, pipeline: bool) -> None:
        """Build the backend for the first frame's size (export, compile), then start the clock."""
        self.predictor(frame.rgb, at_network=self.at_network)
        counts = getattr(self.predictor, "frames_in_flight", None)
        self.tally.in_flight = max(1, int(counts(*frame.rgb.shape[:2]))) if counts and pipeline else 1
        self.tally.start = frame.arrival = time.perf_counter()

    def frames(self, source: Iterator) -> Iterator[tuple[int, np.ndarray, Any, float | None]]:
        """(seq, RGB, meta, at) of every frame, the time spent reading counted; the source closed after."""
        try:
            for seq in itertools.count():
                t0 = time.perf_counter()
                item = next(source, None)
                self.tally.decode_s += time.perf_counter() - t0
                if item is None:
                    return
                self.tally.read += 1
                yield (seq, *item)
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    def emit(self, write: Write, frame: StreamFrame, last_seq: int) -> int:
        if frame.seq <= last_seq:
            raise RuntimeError(f"frame {frame.seq} reached the writer after frame {last_seq}")
        t0 = time.perf_counter()
        frame.fps = (self.tally.written + 1) / max(t0 - self.tally.start, 1e-9)
        write(frame)
        t1 = time.perf_counter()
        self.tally.write_s += t1 - t0
        self.tally.written += 1
        self.tally.last = t1
        self.tally.latencies.append(t1 - frame.arrival)
        return frame.seq


def _ready(depth: np.ndarray) -> Pending:
    return Pending(lambda: depth)


class _Inline(_Stages):
    """pipeline=false: read, predict, write, one frame after another on the caller's thread."""

    def go(self, source: Iterator, *, realtime: bool, queue_size: int) -> None:
        tally, last = self.tally, -1
        with self.sink() as write, closing(self.frames(source)) as frames:
            for seq, rgb, meta, _ in frames:
                frame = StreamFrame(seq=seq, rgb=rgb, meta=meta, arrival=time.perf_counter())
                if seq == 0:
                    self.warm(frame, pipeline=False)
                frame.depth = self.start(rgb).result()
                tally.network_s += time.perf_counter() - frame.arrival
                last = self.emit(write, frame, last)


class _Pipeline(_Stages):
    """The three stages on threads of their own; the first exception of any of them is kept and raised."""

    def go(self, source: Iterator, *, realtime: bool, queue_size: int) -> None:
        self.stop, self.warmed = threading.Event(), threading.Event()
        self.error: BaseException | None = None
        self.lock = threading.Lock()
        # a live source keeps one frame waiting at most: each one more is a frame time more of latency
        self.inbox: queue.Queue = queue.Queue(maxsize=1 if realtime else queue_size)
        self.outbox: queue.Queue = queue.Queue(maxsize=queue_size)
        self.realtime = realtime
        stages = (lambda: self.reader(source), self.network, self.writer)
        threads = [
            threading.Thread(target=self.guard, args=(stage,), name=name, daemon=True)
            for stage, name in zip(stages, THREADS, strict=True)
        ]
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(POLL_S)
        except BaseException as err:  # Ctrl-C in the caller: stop the stages, then raise it
            self.fail(err)
            for t in threads:
                t.join()
        if self.error is not None:
            raise self.error

    def guard(self, stage: Callable[[], None]) -> None:
        try:
            stage()
        except _Stopped:
            pass
        except BaseException as err:
            self.fail(err)

    def fail(self, err: BaseException) -> None:
        with self.lock:
            if self.error is None:
                self.error = err
        self.stop.set()

    def put(self, box: queue.Queue, item: Any) -> None:
        while True:
            if self.stop.is_set():
                raise _Stopped
            try:
                box.put(item, timeout=POLL_S)
                return
            except queue.Full:
                continue

    def get(self, box: queue.Queue, timeout: float = POLL_S) -> Any:
        if self.stop.is_set():
            raise _Stopped
        return box.get(timeout=timeout)  # queue.Empty: the caller looks again

    def reader(self, source: Iterator) -> None:
        with closing(self.frames(source)) as frames:  # closed on this thread, however the reader ends
            self.read_all(frames)

    def read_all(self, frames: Iterator) -> None:
        at0 = None
        for seq, rgb, meta, at in frames:
            frame = StreamFrame(seq=seq, rgb=rgb, meta=meta, arrival=time.perf_counter())
            if seq == 0:  # the network builds its backend on it, then the clock starts
                at0 = at
                self.put(self.inbox, frame)
                while not self.warmed.wait(POLL_S):
                    if self.stop.is_set():
                        raise _Stopped
                continue
            if self.realtime and at is not None and at0 is not None:  # a recording at its own rate
                delay = self.tally.start + (at - at0) - time.perf_counter()
                if delay > 0 and self.stop.wait(delay):
                    raise _Stopped
                frame.arrival = time.perf_counter()
            if not self.realtime:
                self.put(self.inbox, frame)
                continue
            try:
                self.inbox.put_nowait(frame)
            except queue.Full:  # the network is behind: drop the oldest waiting frame, keep this one
                try:
                    self.inbox.get_nowait()
                    self.tally.dropped += 1
                except queue.Empty:  # the network took it meanwhile
                    pass
                self.inbox.put_nowait(frame)  # the reader is the only one that puts
            if self.stop.is_set():
                raise _Stopped
        self.put(self.inbox, END)

    def network(self) -> None:
        pending: deque[tuple[StreamFrame, Pending]] = deque()  # started, in order
        busy_since = 0.0

        def collect() -> None:  # the oldest frame's depth, to the writer
            frame, job = pending[0]
            frame.depth = job.result()
            pending.popleft()
            if not pending:
                self.tally.network_s += time.perf_counter() - busy_since
            self.put(self.outbox, frame)

        try:
            while True:
                if pending and (len(pending) >= self.tally.in_flight or pending[0][1].done()):
                    collect()
                    continue
                try:  # with frames in the network, look at the oldest again soon
                    item = self.get(self.inbox, 0.002 if pending else POLL_S)
                except queue.Empty:
                    continue
                if item is END:
                    while pending:
                        collect()
                    self.put(self.outbox, END)
                    return
                if item.seq == 0:
                    self.warm(item, pipeline=True)
                    self.warmed.set()
                if not pending:
                    busy_since = time.perf_counter()
                pending.append((item, self.start(item.rgb)))
        finally:
            for _, job in pending:  # stopped: no request may still be running when the caller goes on
                try:
                    job.result()
                except Exception:
                    pass

    def writer(self) -> None:
        last = -1
        with self.sink() as write:  # an exception here (another stage's _Stopped too) removes the output
            while True:
                try:
                    frame = self.get(self.outbox)
                except queue.Empty:
                    continue
                if frame is END:
                    return
                last = self.emit(write, frame, last)
