"""Segment validation, snapping to frames and agreement with gold, against naive references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planit.segments import (
    Segment,
    SegmentError,
    agreement,
    snap_to_frame,
    trajectory_score,
    validate_segments,
)

FPS, N = 10.0, 21  # 2.1 s of video


def _valid(*segments: Segment, max_segments: int = 100) -> list[Segment]:
    return validate_segments(segments, fps=FPS, n_frames=N, max_segments=max_segments)


def test_snapping_lands_on_frame_boundaries() -> None:
    rng = np.random.default_rng(0)
    for t in rng.uniform(-1, 3, 200):
        snapped = snap_to_frame(float(t), FPS, N)
        k = snapped * FPS
        assert abs(k - round(k)) < 1e-9
        assert 0 <= round(k) <= N
        assert abs(snapped - min(max(t, 0), N / FPS)) <= 0.5 / FPS + 1e-12


def test_valid_segments_come_back_snapped_and_ordered() -> None:
    out = _valid(Segment(1.04, 1.51, "good"), Segment(0.0, 0.96, "bad"), Segment(1.51, 2.1, "bad"))
    assert out == [Segment(0.0, 1.0, "bad"), Segment(1.0, 1.5, "good"), Segment(1.5, 2.1, "bad")]


@pytest.mark.parametrize(
    ("segments", "field", "words"),
    [
        ([], "segments", "at least one"),
        ([Segment(1.0, 0.5, "bad")], "segments[0].end_s", "not after"),
        ([Segment(0.0, 2.5, "bad")], "segments[0].end_s", "after the video ends"),
        ([Segment(-0.5, 1.0, "bad")], "segments[0].start_s", "before the video starts"),
        ([Segment(math.nan, 1.0, "bad")], "segments[0].start_s", "finite"),
        ([Segment(0.0, math.inf, "bad")], "segments[0].end_s", "finite"),
        ([Segment(0.0, 1.0, "awful")], "segments[0].label", "not one of"),
        ([Segment(0.50, 0.54, "bad")], "segments[0]", "shorter than one frame"),
        ([Segment(0.0, 1.0, "bad"), Segment(0.8, 1.5, "good")], "segments[1]", "overlap"),
    ],
)
def test_invalid_segments_name_the_problem(segments: list[Segment], field: str, words: str) -> None:
    with pytest.raises(SegmentError, match=words) as caught:
        _valid(*segments)
    assert caught.value.field == field


def test_too_many_segments() -> None:
    many = [Segment(i / 10, (i + 1) / 10, "neutral") for i in range(21)]
    assert len(_valid(*many)) == 21
    with pytest.raises(SegmentError, match="at most 20"):
        _valid(*many, max_segments=20)


def _naive_agreement(answer: list[Segment], reference: list[Segment]) -> float | None:
    hits = total = 0
    for i in range(N):
        t = (i + 0.5) / FPS
        ref = next((s.label for s in reference if s.start_s <= t < s.end_s), None)
        if ref is None:
            continue
        total += 1
        got = next((s.label for s in answer if s.start_s <= t < s.end_s), None)
        hits += got == ref
    return hits / total if total else None


def test_agreement_matches_a_frame_by_frame_count() -> None:
    rng = np.random.default_rng(3)
    labels = ["bad", "neutral", "good"]
    for _ in range(100):

        def random_segments() -> list[Segment]:
            cuts = sorted(set(rng.integers(0, N + 1, 6).tolist()))
            return [
                Segment(a / FPS, b / FPS, labels[int(rng.integers(3))])
                for a, b in zip(cuts[::2], cuts[1::2], strict=False)
                if b > a
            ]

        answer, reference = random_segments(), random_segments()
        assert agreement(answer, reference, fps=FPS) == _naive_agreement(answer, reference)


def test_agreement_extremes() -> None:
    gold = [Segment(0.5, 1.5, "bad")]
    assert agreement([Segment(0.0, 2.1, "bad")], gold, fps=FPS) == 1.0
    assert agreement([Segment(0.0, 2.1, "good")], gold, fps=FPS) == 0.0
    assert agreement([Segment(0.5, 1.0, "bad")], gold, fps=FPS) == 0.5
    assert agreement([Segment(0.0, 1.0, "bad")], [], fps=FPS) is None


def test_trajectory_score_is_the_minimum() -> None:
    assert trajectory_score([Segment(0, 1, "good"), Segment(1, 2, "neutral")]) == 3
    assert trajectory_score([Segment(0, 1, "good"), Segment(1, 2, "bad")]) == 1
