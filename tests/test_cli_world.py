"""``planit envs``, ``planit trajectories`` and ``planit data`` as real processes."""

from __future__ import annotations

import subprocess
from pathlib import Path

import cv2
import pytest
from sqlalchemy import Engine

from app.settings import Settings
from tests.helpers import run_planit

pytestmark = pytest.mark.slow


def _planit(settings: Settings, *args: str) -> subprocess.CompletedProcess[str]:
    return run_planit(settings, *args, timeout_s=300)


def _build(settings: Settings, export_to: Path) -> str:
    generated = _planit(
        settings, "envs", "generate", "--bedrooms", "2", "--living-rooms", "2", "--seed", "3"
    )
    assert generated.returncode == 0, generated.stderr
    sampled = _planit(settings, "trajectories", "sample", "--per-env", "3", "--seed", "1")
    assert sampled.returncode == 0, sampled.stderr
    assert "stored 12 trajectories in 4 rooms" in sampled.stdout
    exported = _planit(settings, "data", "export", str(export_to))
    assert exported.returncode == 0, exported.stderr
    return generated.stdout


def test_generate_sample_export_reproducibly(
    settings: Settings, engine: Engine, tmp_path: Path
) -> None:
    out = _build(settings, tmp_path / "first")
    assert "stored 4 rooms" in out
    assert "mean activities per bedroom:" in out
    assert "mean activities per living room:" in out

    again = _planit(settings, "envs", "generate", "--bedrooms", "2", "--seed", "3")
    assert again.returncode == 1
    assert "already exist" in again.stderr

    drawn = _planit(
        settings,
        "envs",
        "draw",
        "bedroom-s3-000",
        "--trajectories",
        "--out",
        str(tmp_path / "room.png"),
    )
    assert drawn.returncode == 0, drawn.stderr
    image = cv2.imread(str(tmp_path / "room.png"))
    assert image is not None
    assert image.shape[0] > 400
    assert image.shape[1] > 400

    listing = _planit(settings, "envs", "list")
    assert listing.stdout.count("  3 paths") == 4


def test_same_seeds_same_export(tmp_path: Path) -> None:
    """Two empty databases, the same commands: byte-identical exports."""
    exports = []
    for name in ("a", "b"):
        db = tmp_path / name
        db.mkdir()
        local = Settings(
            database_url=f"sqlite:///{db / 'planit.db'}", var_dir=db, environment="test"
        )
        assert _planit(local, "db", "upgrade").returncode == 0
        _build(local, db / "export")
        exports.append(db / "export")
    for file in ("environments.jsonl", "trajectories.jsonl", "labels.jsonl", "dataset.json"):
        assert (exports[0] / file).read_bytes() == (exports[1] / file).read_bytes(), file


def test_draw_unknown_room(settings: Settings, engine: Engine, tmp_path: Path) -> None:
    result = _planit(settings, "envs", "draw", "nope", "--out", str(tmp_path / "x.png"))
    assert result.returncode == 2
    assert "no environment 'nope'" in result.stderr


def test_import_reports_problems(settings: Settings, engine: Engine, tmp_path: Path) -> None:
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "environments.jsonl").write_text('{"id": "x"}\n')
    result = _planit(settings, "data", "import", str(tmp_path / "bad"))
    assert result.returncode == 1
    assert "environments.jsonl:1: spec: Field required" in result.stderr
