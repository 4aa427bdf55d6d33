"""Labelled time segments of a video: snapping to frames, validation, agreement.

Times are seconds. A video of ``n_frames`` frames at ``fps`` lasts
``n_frames / fps`` seconds and frame ``i`` is on screen over
``[i / fps, (i + 1) / fps)``, so the boundaries a segment may start or end on
are ``k / fps`` for ``k = 0 … n_frames``. Snapping a time to the nearest
boundary makes what was stored equal to what the annotator saw; a segment
covers at least one frame.

Validation is the server's authority over what a browser sends: every problem
raises :class:`SegmentError` naming the segment (``segments[2].end_s``) and what
to change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

Label = Literal["bad", "neutral", "good"]
LABELS: tuple[Label, ...] = ("bad", "neutral", "good")

#: Paper's scores of the labels (PLANIT_MODEL.md): bad 1, neutral 3, good 5.
LABEL_SCORE: dict[str, int] = {"bad": 1, "neutral": 3, "good": 5}

#: Slack for float noise when a time is compared with 0 or the duration, in seconds.
#: Far below a frame (0.1 s at 10 fps), far above rounding in a JSON round trip.
TIME_EPS_S = 1e-6


@dataclass(frozen=True)
class Segment:
    """A stretch ``[start_s, end_s)`` of a video with its label."""

    start_s: float
    end_s: float
    label: str


class SegmentError(ValueError):
    """A submitted segment list is invalid; ``field`` says where (``segments[1].end_s``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


def snap_to_frame(t: float, fps: float, n_frames: int) -> float:
    """The frame boundary ``k / fps`` nearest to ``t``, with ``0 <= k <= n_frames``."""
    k = min(max(round(t * fps), 0), n_frames)
    return k / fps


def validate_segments(
    segments: Sequence[Segment],
    *,
    fps: float,
    n_frames: int,
    max_segments: int,
) -> list[Segment]:
    """Check ``segments`` against a video and return them snapped to frames, in time order.

    Raises :class:`SegmentError` for: no segments, more than ``max_segments``, a
    non-finite or negative time, a time past the video's end, an unknown label,
    a segment shorter than one frame after snapping, and overlapping segments.
    Segments may touch (one ends on the frame the next starts on).
    """
    if not segments:
        raise SegmentError("segments", "at least one segment is needed; mark the part you judged")
    if len(segments) > max_segments:
        raise SegmentError(
            "segments", f"{len(segments)} segments; at most {max_segments} are accepted"
        )
    duration = n_frames / fps
    snapped: list[tuple[int, Segment]] = []
    for i, seg in enumerate(segments):
        where = f"segments[{i}]"
        for name, t in (("start_s", seg.start_s), ("end_s", seg.end_s)):
            if not math.isfinite(t):
                raise SegmentError(f"{where}.{name}", f"{t} is not a finite number of seconds")
            if t < -TIME_EPS_S:
                raise SegmentError(f"{where}.{name}", f"{t} s is before the video starts (0 s)")
            if t > duration + TIME_EPS_S:
                raise SegmentError(
                    f"{where}.{name}", f"{t} s is after the video ends ({duration:.3f} s)"
                )
        if seg.label not in LABELS:
            raise SegmentError(f"{where}.label", f"{seg.label!r} is not one of {', '.join(LABELS)}")
        if not seg.start_s < seg.end_s:
            raise SegmentError(
                f"{where}.end_s", f"ends at {seg.end_s} s, not after its start {seg.start_s} s"
            )
        start = snap_to_frame(seg.start_s, fps, n_frames)
        end = snap_to_frame(seg.end_s, fps, n_frames)
        if end - start < 0.5 / fps:
            raise SegmentError(
                f"{where}", f"shorter than one frame ({1 / fps:.3f} s) once snapped to frames"
            )
        snapped.append((i, Segment(start, end, seg.label)))
    snapped.sort(key=lambda item: item[1].start_s)
    for (i, prev), (j, seg) in pairwise(snapped):
        if seg.start_s < prev.end_s - 0.5 / fps:
            raise SegmentError(
                f"segments[{j}]",
                f"starts at {seg.start_s:.3f} s, inside segments[{i}] "
                f"({prev.start_s:.3f} to {prev.end_s:.3f} s); segments must not overlap",
            )
    return [seg for _, seg in snapped]


def label_at(segments: Sequence[Segment], t: float) -> str | None:
    """The label covering time ``t``, or None where nothing was labelled."""
    for seg in segments:
        if seg.start_s <= t < seg.end_s:
            return seg.label
    return None


def agreement(
    answer: Sequence[Segment], reference: Sequence[Segment], *, fps: float
) -> float | None:
    """How much of the reference's labelled time ``answer`` labels the same, in [0, 1].

    Sampled at frame centres ``(i + 0.5) / fps`` inside the reference segments;
    time the annotator left unlabelled counts as a disagreement. None when the
    reference covers no frame.
    """
    hits = total = 0
    for ref in reference:
        first = math.floor(ref.start_s * fps + TIME_EPS_S)
        last = math.ceil(ref.end_s * fps - TIME_EPS_S)
        for i in range(first, last):
            t = (i + 0.5) / fps
            if not ref.start_s <= t < ref.end_s:
                continue
            total += 1
            hits += label_at(answer, t) == ref.label
    return hits / total if total else None


def trajectory_score(segments: Sequence[Segment]) -> int:
    """One annotator's score of a trajectory: the minimum over their segments (1, 3 or 5)."""
    return min(LABEL_SCORE[s.label] for s in segments)
