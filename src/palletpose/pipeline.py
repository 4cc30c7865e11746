"""The detection pipeline: iterate readers, call the detector, feed the writers.

No command-line code lives here (the ``palletpose detect`` command is a thin shell over
it), so the same runner serves scripts and tests::

    from palletpose.pipeline import DetectionPipeline
    from palletpose.io import JsonlWriter

    summary = DetectionPipeline(["run1/depth"], writers=[JsonlWriter("out.jsonl")]).run()

A reader that cannot be opened, a frame that cannot be read and a frame the detector refuses
each give one ``{"source": ..., "error": ...}`` record; the run goes on. Writers are
committed at the end (also after Ctrl-C, with the frames done so far) and discarded when the
run fails.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from palletpose.config import DetectorConfig
from palletpose.core.detector import PalletDetector
from palletpose.io.base import FrameItem, FrameOutcome, Reader, ReaderOptions, Writer
from palletpose.io.errors import InputError
from palletpose.io.registry import open_reader
from palletpose.types import DetectionResult

__all__ = ["DetectionPipeline", "RunSummary", "iter_items", "make_record", "run_pipeline"]


@dataclass
class RunSummary:
    """Counts and timings of a run."""

    frames: int = 0
    ok: int = 0
    errors: int = 0
    with_detections: int = 0
    detections: int = 0
    by_type: Counter[str] = field(default_factory=Counter)
    detector_ms: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    interrupted: bool = False
    first_errors: list[str] = field(default_factory=list)

    def add(self, outcome: FrameOutcome) -> None:
        self.frames += 1
        if outcome.error is not None:
            self.errors += 1
            if len(self.first_errors) < 5:
                self.first_errors.append(outcome.error)
            return
        self.ok += 1
        dets = outcome.record.get("detections", [])
        self.detections += len(dets)
        self.with_detections += bool(dets)
        self.by_type.update(d["pallet_type"] for d in dets)
        total = outcome.record.get("timing_ms", {}).get("total")
        if total is not None:
            self.detector_ms.append(float(total))

    def timing(self) -> dict[str, float]:
        if not self.detector_ms:
            return {}
        a = np.asarray(self.detector_ms)
        return {
            "mean": float(a.mean()),
            "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)),
            "max": float(a.max()),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "ok": self.ok,
            "errors": self.errors,
            "with_detections": self.with_detections,
            "detections": self.detections,
            "by_type": dict(sorted(self.by_type.items())),
            "detector_ms": {k: round(v, 3) for k, v in self.timing().items()},
            "wall_s": round(self.wall_s, 3),
            "interrupted": self.interrupted,
        }


def make_record(
    item: FrameItem, result: DetectionResult | None, *, diagnostics: bool = False
) -> dict[str, Any]:
    """The CONVENTIONS record of one frame (``topic`` only for bag frames)."""
    if item.error is not None or result is None:
        rec: dict[str, Any] = {"source": item.source}
        if item.topic is not None:
            rec["topic"] = item.topic
            rec["stamp_ns"] = item.stamp_ns
        rec["error"] = item.error or "no result"
        return rec
    rec = result.to_record(item.source, item.stamp_ns, diagnostics=diagnostics)
    if item.topic is not None:
        rec = {"source": rec.pop("source"), "topic": item.topic, **rec}
    return rec


def iter_items(
    inputs: Iterable[str | Reader],
    options: ReaderOptions | None = None,
    reader: str | None = None,
    on_open: Callable[[Reader], None] | None = None,
) -> Iterator[FrameItem]:
    """Every frame of every input in turn; an input that fails gives one error item."""
    options = options or ReaderOptions()
    for inp in inputs:
        src = inp if isinstance(inp, str) else inp.path
        try:
            r = open_reader(inp, reader, options) if isinstance(inp, str) else inp
        except InputError as e:
            yield FrameItem(source=src, error=str(e))
            continue
        if on_open is not None:
            on_open(r)
        try:
            yield from r
        except InputError as e:
            yield FrameItem(source=src, error=str(e))
        finally:
            r.close()


class DetectionPipeline:
    """Run a detector over inputs (paths or open readers) and hand outcomes to writers."""

    def __init__(
        self,
        inputs: Sequence[str | Reader],
        *,
        detector: PalletDetector | None = None,
        config: DetectorConfig | None = None,
        writers: Sequence[Writer] = (),
        options: ReaderOptions | None = None,
        reader: str | None = None,
        diagnostics: bool = False,
        max_frames: int | None = None,
        on_frame: Callable[[FrameOutcome], None] | None = None,
        on_open: Callable[[Reader], None] | None = None,
    ) -> None:
        self.inputs = list(inputs)
        self.detector = detector or PalletDetector(config)
        self.writers = list(writers)
        self.options = options or ReaderOptions()
        self.reader = reader
        self.diagnostics = diagnostics
        self.max_frames = max_frames
        self.on_frame = on_frame
        self.on_open = on_open

    def detect(self, item: FrameItem) -> FrameOutcome:
        """Detect on one item; a detector error becomes the frame's error."""
        result = None
        if item.error is None and item.frame is not None:
            t0 = time.perf_counter()
            try:
                result = self.detector.detect(item.frame)
            except ValueError as e:  # refused input (e.g. millimetres passed as metres)
                item.error = f"{item.source}: {e}"
            except Exception as e:  # never let one frame end the run
                item.error = f"{item.source}: detector failed: {type(e).__name__}: {e}"
            else:
                # timing_ms.total is the detector's own time, without reading or decoding.
                if "total" not in result.timings_ms:
                    result.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return FrameOutcome(item, result, make_record(item, result, diagnostics=self.diagnostics))

    def _opened(self, reader: Reader) -> None:
        self.detector.reset()  # a tracked floor (floor.track) belongs to its own input
        if self.on_open is not None:
            self.on_open(reader)

    def outcomes(self) -> Iterator[FrameOutcome]:
        n = 0
        topic: str | None = None
        for item in iter_items(self.inputs, self.options, self.reader, self._opened):
            if self.max_frames is not None and n >= self.max_frames:
                return
            n += 1
            if item.topic != topic:  # frames of another camera in the same bag
                self.detector.reset()
                topic = item.topic
            yield self.detect(item)

    def run(self) -> RunSummary:
        summary = RunSummary()
        t0 = time.perf_counter()
        try:
            for outcome in self.outcomes():
                for w in self.writers:
                    w.write(outcome)
                summary.add(outcome)
                if self.on_frame is not None:
                    self.on_frame(outcome)
        except KeyboardInterrupt:
            summary.interrupted = True  # keep what is done: the records are whole
        except BaseException:
            for w in self.writers:
                w.abort()
            raise
        summary.wall_s = time.perf_counter() - t0
        for w in self.writers:
            w.close()
        return summary


def run_pipeline(inputs: Sequence[str | Reader], **kwargs: Any) -> RunSummary:
    """``DetectionPipeline(inputs, **kwargs).run()``."""
    return DetectionPipeline(inputs, **kwargs).run()
