"""The admin's model version pages over HTTP, on the real app, a real database and real fits.

Versions are learned by ``app.services.learning.learn`` from a simulated crowd
on generated rooms: version 1 from every annotator, then one annotator is
banned and more labels arrive, and version 2 learns without them. The only
hand-made row is a version that was never published (``learn`` always publishes).
The ``client`` fixture logs in through the real ``/admin/login``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import delete, select

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    Artefact,
    Environment,
    Job,
    JobStatus,
    ModelVersion,
    ModelVersionAnnotator,
    utcnow,
)
from app.pages import admin_models
from app.pages.charts import trace_svg
from app.services import learning, model_versions, room_maps, simulation
from app.services.model_evaluation import HELD_OUT, IN_SAMPLE
from app.services.model_versions import ParameterValues, compare_parameters, parameter_table
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.evaluation.learned import AGGREGATIONS
from tests.admin_fixtures import logged_in, page_csrf
from tests.crowd_fixtures import seed_sampled_rooms
from tests.research_fixtures import store_heatmaps
from worker.handlers import HANDLERS
from worker.runner import Worker

pytestmark = pytest.mark.slow


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    """The app with the environment's admin logged in through the login form."""
    with logged_in(settings) as test_client:
        yield test_client


@pytest.fixture
def csrf(client: TestClient) -> str:
    """The logged-in session's CSRF token, as the pages' forms carry it."""
    return page_csrf(client, "/admin/models")


@dataclass(frozen=True)
class Versions:
    first: int
    second: int
    unpublished: int
    banned: int


def _annotators(factory: SessionFactory, version_id: int) -> set[int]:
    with factory() as session:
        return set(
            session.scalars(
                select(ModelVersionAnnotator.annotator_id).where(
                    ModelVersionAnnotator.model_version_id == version_id
                )
            )
        )


@pytest.fixture
def versions(session_factory: SessionFactory, settings: Settings) -> Versions:
    learn_settings = settings.model_copy(update={"learn_restarts": 2})
    seed_sampled_rooms(session_factory, per_category=2, per_room=5)
    crowd = simulation.CrowdSpec(n_annotators=4, labels_per_trajectory=3, seed=2)
    simulation.simulate_crowd(session_factory, learn_settings, crowd)
    first = int(learning.learn(session_factory, learn_settings)["model_version"])
    banned = min(_annotators(session_factory, first))
    with transaction(session_factory) as session:
        session.get_one(Annotator, banned).banned_at = utcnow()
    more = simulation.CrowdSpec(n_annotators=4, labels_per_trajectory=3, seed=3)
    simulation.simulate_crowd(session_factory, learn_settings, more)
    second = int(learning.learn(session_factory, learn_settings)["model_version"])
    with transaction(session_factory) as session:
        source = session.get_one(ModelVersion, first)
        draft = ModelVersion(
            schema_version=source.schema_version,
            parameters=source.parameters,
            log_likelihood_trace=source.log_likelihood_trace,
            n_iter=source.n_iter,
            converged=source.converged,
            n_labels=source.n_labels,
            n_waypoints=source.n_waypoints,
            n_annotators=source.n_annotators,
            last_submission_id=source.last_submission_id,
            fit_seconds=source.fit_seconds,
        )
        session.add(draft)
        session.flush()
        unpublished = draft.id
    return Versions(first, second, unpublished, banned)


def _current(factory: SessionFactory) -> list[int]:
    with factory() as session:
        return list(session.scalars(select(ModelVersion.id).where(ModelVersion.is_current)))


def _annotator_rows(html: str, table_id: str) -> set[int]:
    table = re.search(rf'<table[^>]*id="{table_id}".*?</table>', html, re.S)
    assert table, f"no table {table_id}"
    return {int(i) for i in re.findall(r'data-annotator-id="(\d+)"', table.group(0))}


def _by_labels(factory: SessionFactory, version_id: int) -> list[int]:
    """The version's annotators, most labels first (then by id)."""
    with factory() as session:
        return list(
            session.scalars(
                select(ModelVersionAnnotator.annotator_id)
                .where(ModelVersionAnnotator.model_version_id == version_id)
                .order_by(ModelVersionAnnotator.n_labels.desc(), ModelVersionAnnotator.annotator_id)
            )
        )


def test_the_annotator_tables_show_those_with_most_labels_and_say_how_many(
    client: TestClient,
    session_factory: SessionFactory,
    versions: Versions,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A crowd of thousands is not a page of thousands of rows: each table lists the
    annotators with most labels, and says so when it leaves some out."""
    first, second = _by_labels(session_factory, versions.first), versions.second
    assert len(first) > 2
    monkeypatch.setattr(model_versions, "MAX_ANNOTATOR_ROWS", 2)
    html = client.get(f"/admin/models/{versions.first}").text
    table = re.search(r'<table[^>]*id="annotators-used".*?</table>', html, re.S)
    assert table
    assert [int(i) for i in re.findall(r'data-annotator-id="(\d+)"', table.group(0))] == first[:2]
    assert f"The 2 with the most labels of {len(first)};" in html

    compare = client.get(f"/admin/models/compare?a={versions.first}&b={second}").text
    in_second = set(_by_labels(session_factory, second))
    both = [i for i in first if i in in_second]
    assert len(both) > 2
    assert _annotator_rows(compare, "annotators-both") == set(both[:2])
    assert f"The 2 with the most labels of {len(both)};" in compare
    assert _annotator_rows(compare, "annotators-only-a") == {versions.banned}  # 1 of 1: no note


def test_list_detail_and_compare(
    client: TestClient,
    session_factory: SessionFactory,
    versions: Versions,
) -> None:
    listing = client.get("/admin/models")
    assert listing.status_code == 200
    ids = [int(i) for i in re.findall(r'<tr data-version-id="(\d+)"', listing.text)]
    assert ids == sorted([versions.first, versions.second, versions.unpublished], reverse=True)
    current = re.search(rf'<tr data-version-id="{versions.second}" class="current">', listing.text)
    assert current
    assert "★ current" in listing.text
    assert "not published" in listing.text
    assert 'id="compare-form"' in listing.text
    assert 'action="/admin/models/compare"' in listing.text
    assert client.get("/admin/models?page=2").status_code == 200
    assert client.get("/admin/models?page=0").status_code == 422

    page = client.get(f"/admin/models/{versions.first}")
    assert page.status_code == 200, page.text
    html = page.text
    params = re.search(r'<table[^>]*id="parameters".*?</table>', html, re.S)
    assert params
    for component in ("walking", "watching", "interacting", "sitting", "working", "reaching"):
        assert f'data-component="{component}"' in params.group(0)
    assert "κ" in params.group(0)
    assert "μ" in params.group(0)
    assert "η" in params.group(0)
    trace = re.search(r'<figure class="chart" id="trace-chart"><svg.*?</svg>', html, re.S)
    assert trace
    assert "<polyline" in trace.group(0)
    assert "EM iteration" in trace.group(0)
    assert "log-likelihood per waypoint" in trace.group(0)
    assert f'src="/media/heatmaps/v{versions.first}/activity_heatmap-walking.png"' in html
    assert 'id="learn-settings"' in html
    assert "PLANIT_LEARN_RESTARTS" in html
    assert "Not evaluated yet." in html
    assert f'action="/admin/models/{versions.first}/evaluate"' in html
    assert f'action="/admin/models/{versions.first}/make-current"' in html
    used_first = _annotator_rows(html, "annotators-used")
    assert used_first == _annotators(session_factory, versions.first)
    assert versions.banned in used_first
    assert f'href="/admin/annotators/{versions.banned}"' in html

    second = client.get(f"/admin/models/{versions.second}").text
    used_second = _annotator_rows(second, "annotators-used")
    assert used_second
    assert versions.banned not in used_second
    assert "/make-current" not in second  # it is current

    compare = client.get(f"/admin/models/compare?a={versions.first}&b={versions.second}")
    assert compare.status_code == 200, compare.text
    diffs = re.search(r'<table[^>]*id="parameter-diffs".*?</table>', compare.text, re.S)
    assert diffs
    assert 'class="differs"' in diffs.group(0)
    assert 'class="series-0"' in compare.text
    assert 'class="series-1"' in compare.text
    assert _annotator_rows(compare.text, "annotators-only-a") == {versions.banned}
    assert _annotator_rows(compare.text, "annotators-only-b") == used_second - used_first
    assert _annotator_rows(compare.text, "annotators-both") == used_first & used_second
    side = re.search(
        r'<tr data-kind="activity_heatmap" data-key="walking">.*?</tr>', compare.text, re.S
    )
    assert side
    assert side.group(0).count("<img") == 2
    # Every room row has both versions' cost maps (each version drew its own rooms).
    rooms = re.findall(
        r'<tr data-kind="cost_map" data-key="([^"]+)">(.*?)</tr>', compare.text, re.S
    )
    assert rooms
    for key, row in rooms:
        for version in (versions.first, versions.second):
            assert f'src="/media/heatmaps/v{version}/cost_map-{key}.png"' in row, (key, version)

    # Bad input is a 4xx, never a 500.
    assert client.get("/admin/models/999999").status_code == 404
    assert client.get("/admin/models/0").status_code == 422
    assert client.get(f"/admin/models/compare?a={versions.first}&b=999999").status_code == 404
    assert client.get(f"/admin/models/compare?a={versions.first}").status_code == 422
    assert client.get("/admin/models/compare?a=x&b=1").status_code == 422
    assert client.get(f"/admin/models/compare?a={2**40}&b=1").status_code == 422


def test_make_current_switches_the_one_current_version(
    client: TestClient,
    csrf: str,
    session_factory: SessionFactory,
    versions: Versions,
) -> None:
    assert _current(session_factory) == [versions.second]
    url = f"/admin/models/{versions.first}/make-current"
    assert client.post(url, data={}).status_code == 403  # no CSRF token
    assert _current(session_factory) == [versions.second]

    made = client.post(url, data={"csrf_token": csrf})
    assert made.status_code == 303
    assert made.headers["location"] == f"/admin/models/{versions.first}"
    assert _current(session_factory) == [versions.first]
    page = client.get(made.headers["location"])
    assert f"Version {versions.first} made the current model by admin." in page.text
    # The public pages and the API follow the current version.
    assert client.get("/api/v1/models/latest").json()["id"] == versions.first
    assert f"model version {versions.first}" in client.get("/models").text
    with session_factory() as session:
        first_maps = session.scalars(
            select(Artefact.path).where(Artefact.model_version_id == versions.first)
        ).all()
    assert first_maps
    assert f'src="/media/{first_maps[0]}"' in client.get("/models").text

    again = client.post(url, data={"csrf_token": csrf})
    assert again.status_code == 303
    assert "already the current model" in client.get(again.headers["location"]).text
    assert _current(session_factory) == [versions.first]

    never = client.post(
        f"/admin/models/{versions.unpublished}/make-current", data={"csrf_token": csrf}
    )
    assert never.status_code == 409
    assert "never published" in never.json()["detail"]
    missing = client.post("/admin/models/999999/make-current", data={"csrf_token": csrf})
    assert missing.status_code == 404
    assert _current(session_factory) == [versions.first]

    back = client.post(f"/admin/models/{versions.second}/make-current", data={"csrf_token": csrf})
    assert back.status_code == 303
    assert _current(session_factory) == [versions.second]


def _metric_values(split: dict[str, Any]) -> list[float]:
    values = []
    for category in split["categories"].values():
        assert set(category["metrics"]) == set(AGGREGATIONS)
        for by_metric in category["metrics"].values():
            assert set(by_metric) == {"misclassification", "ndcg@1", "ndcg@3", "ndcg@5", "ndcg@all"}
            values += [m["mean"] for m in by_metric.values() if m["mean"] is not None]
    return values


def test_evaluate_queues_a_job_whose_handler_stores_metrics(
    client: TestClient,
    csrf: str,
    session_factory: SessionFactory,
    settings: Settings,
    versions: Versions,
) -> None:
    url = f"/admin/models/{versions.first}/evaluate"
    assert client.post(url, data={}).status_code == 403
    queued = client.post(url, data={"csrf_token": csrf})
    assert queued.status_code == 303
    assert queued.headers["location"] == f"/admin/models/{versions.first}"
    twice = client.post(url, data={"csrf_token": csrf})
    assert "already queued" in client.get(twice.headers["location"]).text
    with session_factory() as session:
        evaluations = session.scalars(select(Job).where(Job.kind == "evaluate_model")).all()
    assert [(j.payload, j.status) for j in evaluations] == [
        ({"model_version_id": versions.first}, JobStatus.queued)
    ]
    assert "An evaluation is queued" in client.get(f"/admin/models/{versions.first}").text
    assert (
        client.post("/admin/models/999999/evaluate", data={"csrf_token": csrf}).status_code == 404
    )

    worker = Worker(
        settings=settings,
        session_factory=session_factory,
        handlers=HANDLERS,
        kinds=["evaluate_model"],
    )
    assert worker.run(max_jobs=1, exit_when_idle=True) == 1
    with session_factory() as session:
        job = session.get_one(Job, evaluations[0].id)
        version = session.get_one(ModelVersion, versions.first)
        assert job.status is JobStatus.done, job.last_error
        evaluation = version.evaluation
        assert version.evaluated_at is not None
    assert evaluation is not None
    held_out, in_sample = evaluation["splits"][HELD_OUT], evaluation["splits"][IN_SAMPLE]
    # Version 1 learned from the first crowd; the second crowd's labels (not the banned
    # annotator's) are held out.
    assert in_sample["n_trajectories"] > 0
    assert held_out["n_trajectories"] > 0
    assert set(in_sample["categories"]) == {"bedroom", "living_room"}
    for split in (held_out, in_sample):
        values = _metric_values(split)
        assert values
        assert all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values)
        for category in split["categories"].values():
            assert category["n_rooms"] == 2
            assert category["n_trajectories"] > 0

    page = client.get(f"/admin/models/{versions.first}").text
    assert "Not evaluated yet." not in page
    assert 'data-split="held_out"' in page
    assert 'data-split="in_sample"' in page
    assert "optimistic" in page
    assert "Evaluate again" in page
    listing = client.get("/admin/models").text
    row = re.search(rf'<tr data-version-id="{versions.first}".*?</tr>', listing, re.S)
    assert row
    assert "not yet" not in row.group(0)


def test_parameter_comparison_wraps_angles_and_names_what_one_side_lacks() -> None:
    a = parameter_table(REFERENCE_PARAMS)
    b: dict[str, ParameterValues] = {
        **a,
        "walking": {**a["walking"], "mu_h": 179.0},
        "presence": {"eta": 0.1},
    }
    a["walking"]["mu_h"] = -179.0
    diffs = {(d.component, d.field): d for d in compare_parameters(a, b)}
    walking = diffs[("walking", "mu_h")]
    assert walking.diff == pytest.approx(-2.0)  # -179° to 179° is 2° the short way round
    assert walking.differs
    assert not diffs[("walking", "kappa_h")].differs
    assert diffs[("presence", "eta")].a is None
    assert diffs[("presence", "eta")].differs
    assert ("sitting", "mu_o") not in diffs  # applies to neither


def test_trace_plot_labels_its_axes_and_copes_with_short_traces() -> None:
    svg = str(trace_svg([("v", [-3.0, -2.0, -1.5])], title="t"))
    assert svg.startswith("<svg")
    assert "EM iteration" in svg
    assert "log-likelihood per waypoint" in svg
    assert svg.count("<circle") == 3
    one = str(trace_svg([("v", [-2.0])], title="t"))
    assert one.count("<circle") == 1
    assert "nan" not in one
    empty = str(trace_svg([("v", [])], title="<b>"))
    assert "no finite values" in empty
    assert "&lt;b&gt;" in empty  # titles are escaped


def test_compare_shows_both_versions_cost_maps_of_the_same_rooms(
    client: TestClient,
    session_factory: SessionFactory,
    versions: Versions,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Each version drew a different room first, and the gallery holds one room: the row
    # must still show that room under both versions, not a's map beside a blank.
    monkeypatch.setattr(admin_models, "MAX_GALLERY_ROOMS", 1)
    with transaction(session_factory) as session:
        (first_room,) = room_maps.drawn_rooms(session, versions.first, 1)
        other = next(e for e in session.scalars(select(Environment.id)).all() if e != first_room)
        session.execute(
            delete(Artefact).where(
                Artefact.model_version_id == versions.second, Artefact.kind == "cost_map"
            )
        )
    store_heatmaps(session_factory, versions.second, [other], kind="cost_map")
    compare = client.get(f"/admin/models/compare?a={versions.first}&b={versions.second}")
    assert compare.status_code == 200, compare.text
    rows = re.findall(r'<tr data-kind="cost_map" data-key="([^"]+)">(.*?)</tr>', compare.text, re.S)
    assert [key for key, _ in rows] == [first_room]
    for version in (versions.first, versions.second):
        assert f'src="/media/heatmaps/v{version}/cost_map-{first_room}.png"' in rows[0][1]
