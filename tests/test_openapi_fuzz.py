"""schemathesis against ``/openapi.json`` of a real uvicorn: no 5xx, every status code
is one the document names for the operation, and every response (body, content type,
required headers) conforms to what the document gives for its status code.

Each operation is fuzzed twice: with requests drawn from its schema, and with requests
that break it (schemathesis's negative mode), which is where the 4xx come from.

The database holds one generated room with sampled trajectories, a stored model
version and an API key that every request outside the crowd's routes carries, so
requests that name real things get past the 404s and the keyed routes (planning,
exports) are exercised too. The number of examples per operation is bounded
(:data:`EXAMPLES_PER_OPERATION`) to keep the suite fast; hypothesis keeps no
example database and draws from a fixed seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, seed
from hypothesis import settings as hypothesis_settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode, checks

from app import migrate
from app.db import build_engine, build_session_factory, transaction
from app.services import api_keys, world
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.dataset import generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from tests.helpers import serving
from tests.research_fixtures import store_model

pytestmark = pytest.mark.slow

#: Examples hypothesis draws per operation.
EXAMPLES_PER_OPERATION = 12
CROWD_PATHS = ("/api/v1/crowd", "/api/v1/labels")
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.response_schema_conformance,
    checks.content_type_conformance,
    checks.response_headers_conformance,
]
MODES = (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)


def _seed_database(settings: Settings) -> str:
    """Fill the database; the plaintext of its API key."""
    engine = build_engine(settings, name="planit-fuzz")
    try:
        migrate.upgrade(engine)
        rooms = generate_rooms(0, 1, seed=3)
        factory = build_session_factory(engine)
        with transaction(factory) as session:
            world.add_environments(session, rooms)
            world.add_trajectories(
                session, sample_room(rooms[0].spec, 3, SamplerConfig(n_trajectories=2))
            )
            key = api_keys.create(session, "fuzz", rate_limit_per_minute=100_000).plaintext
        store_model(factory, REFERENCE_PARAMS)
    finally:
        engine.dispose()
    return key


@pytest.fixture(scope="module")
def live_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Any, str]]:
    root: Path = tmp_path_factory.mktemp("fuzz")
    settings = Settings(
        database_url=f"sqlite:///{root / 'planit.db'}",
        var_dir=root / "var",
        media_root=root / "var" / "media",
        environment="test",
    )
    key = _seed_database(settings)
    with serving(settings) as base:
        yield schemathesis.openapi.from_url(f"{base}/openapi.json"), key


def _fuzz(operation: Any, headers: dict[str, str], mode: GenerationMode) -> None:
    @seed(0)
    @hypothesis_settings(
        max_examples=EXAMPLES_PER_OPERATION,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=operation.as_strategy(generation_mode=mode))
    def call(case: Any) -> None:
        case.call_and_validate(headers=headers, checks=CHECKS)

    try:
        call()
    except Unsatisfiable:
        # An operation without parameters or a body has no request that breaks its schema.
        if mode is not GenerationMode.NEGATIVE:
            raise
    except Exception as exc:
        raise AssertionError(f"{operation.label} ({mode.value}): {exc}") from exc


def test_every_operation_answers_within_its_schema(live_schema: tuple[Any, str]) -> None:
    schema, key = live_schema
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) > 10
    for operation in operations:
        # The crowd's routes read a Bearer header as a labeling-session token: no key there.
        crowd = operation.path.startswith(CROWD_PATHS)
        for mode in MODES:
            _fuzz(operation, {} if crowd else {"Authorization": f"Bearer {key}"}, mode)
