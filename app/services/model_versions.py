"""Model versions for the admin pages: the list, one version read for people, two compared,
switching the current version, and asking for an evaluation (docs/admin-pages.md).

Switching flushes and never commits: the request's transaction commits at the
edge. The current heatmaps are those of the current version (app.services.learning),
so ``/models`` and ``/api/v1/models/latest`` follow a switch at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from sqlalchemy import ColumnElement, exists, func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, aliased

from app.models import (
    Annotator,
    AnnotatorSource,
    Artefact,
    ModelVersion,
    ModelVersionAnnotator,
    TrajectoryInformativeness,
)
from app.services import informativeness, jobs
from app.services.errors import Conflict, NotFound
from app.services.paging import Page, RowT
from planit.affordance.params import AT_A_DISTANCE, TYPES, AffordanceParams, params_from_json

#: The job kind that scores a version on the labelled trajectories (worker/handlers.py).
EVALUATE_KIND = "evaluate_model"

#: The parameters shown per component, in this order: (key, label, unit).
PARAMETER_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("eta", "η (mixture weight)", ""),
    ("mu_h", "human side μ", "°"),
    ("kappa_h", "human side κ", ""),
    ("mu_o", "target side μ", "°"),
    ("kappa_o", "target side κ", ""),
    ("alpha", "edge Beta α", ""),  # noqa: RUF001 - the paper's letter
    ("beta", "edge Beta β", ""),
    ("g", "distance mean", "m"),
    ("sd", "distance sd", "m"),
    ("corridor_sd", "corridor sd", "m"),
)
#: Fields that are angles: their difference is wrapped to (-180°, 180°].
ANGLES = frozenset({"mu_h", "mu_o"})
#: The row of the optional uniform background component (only its η).
BACKGROUND = "background"

#: A component's parameters: field key -> value (None where it does not apply).
ParameterValues = dict[str, float | None]


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _sqrt(x: float) -> float | None:
    return math.sqrt(x) if math.isfinite(x) and x >= 0 else None


def read_params(version: ModelVersion) -> AffordanceParams | None:
    """The version's parameters, or None when this code cannot read their JSON layout."""
    try:
        return params_from_json(version.parameters)
    except (ValueError, TypeError, AttributeError):
        return None


def parameter_table(params: AffordanceParams) -> dict[str, ParameterValues]:
    """Component name -> its parameters as people read them (μ in degrees, sd not variance).

    Every component in use (:attr:`AffordanceParams.components`), then
    :data:`BACKGROUND` (η₀ only) when the model has the background component.
    """
    table: dict[str, ParameterValues] = {}
    for i in params.components:
        far = bool(AT_A_DISTANCE[i])
        table[TYPES[i].value] = {
            "eta": _finite(params.eta[i]),
            "mu_h": _finite(float(np.degrees(params.mu_h[i]))),
            "kappa_h": _finite(params.kappa_h[i]),
            "mu_o": _finite(float(np.degrees(params.mu_o[i]))) if far else None,
            "kappa_o": _finite(params.kappa_o[i]) if far else None,
            "alpha": _finite(params.alpha[i]) if far else None,
            "beta": _finite(params.beta[i]) if far else None,
            "g": None if far else _finite(params.g[i]),
            "sd": None if far else _sqrt(params.s2[i]),
            "corridor_sd": _sqrt(params.s2_lat[i]) if far else None,
        }
    if params.background:
        table[BACKGROUND] = {key: None for key, _, _ in PARAMETER_FIELDS}
        table[BACKGROUND]["eta"] = float(params.eta0[0])
    return table


@dataclass(frozen=True)
class ParameterDiff:
    """One parameter of one component in two versions; ``diff`` is b - a."""

    component: str
    field: str
    label: str
    unit: str
    a: float | None
    b: float | None
    diff: float | None

    @property
    def differs(self) -> bool:
        """Present in one only, or apart by more than the page shows: angles by 0.05° or
        more, other values by more than 0.005 % of the larger."""
        if self.a is None or self.b is None or self.diff is None:
            return True
        if self.field in ANGLES:
            return abs(self.diff) >= 0.05
        return abs(self.diff) > 5e-5 * max(abs(self.a), abs(self.b))


def compare_parameters(
    a: dict[str, ParameterValues], b: dict[str, ParameterValues]
) -> list[ParameterDiff]:
    """Every parameter either version has, in component then field order."""
    out: list[ParameterDiff] = []
    for component in [*a, *(c for c in b if c not in a)]:
        for key, label, unit in PARAMETER_FIELDS:
            va, vb = a.get(component, {}).get(key), b.get(component, {}).get(key)
            if va is None and vb is None:
                continue
            diff = None if va is None or vb is None else vb - va
            if diff is not None and key in ANGLES:
                diff = -((-diff + 180.0) % 360.0 - 180.0)  # into (-180, 180]
            out.append(ParameterDiff(component, key, label, unit, va, vb, diff))
    return out


def final_log_likelihood(version: ModelVersion) -> float | None:
    """The trace's last value (the fit's mean objective per waypoint), None if none."""
    trace = version.log_likelihood_trace
    return _finite(float(trace[-1])) if trace else None


@dataclass(frozen=True)
class VersionRow:
    """One line of the versions list."""

    version: ModelVersion
    final_log_likelihood: float | None


@dataclass(frozen=True)
class VersionPage:
    """One page of versions, newest first."""

    rows: list[VersionRow]
    total: int
    page: int
    n_pages: int


def list_versions(session: Session, *, page: int, per_page: int) -> VersionPage:
    """Versions newest first (id descending), ``per_page`` from page ``page`` (1-based)."""
    total = session.scalar(select(func.count()).select_from(ModelVersion)) or 0
    versions = session.scalars(
        select(ModelVersion)
        .order_by(ModelVersion.id.desc())
        .offset((page - 1) * per_page)
        .limit(per_page)
    )
    rows = [VersionRow(v, final_log_likelihood(v)) for v in versions]
    return VersionPage(rows, total, page, max(1, math.ceil(total / per_page)))


def version_ids(session: Session, *, limit: int) -> list[int]:
    """The newest ``limit`` version ids, newest first (the compare form's choices)."""
    return list(
        session.scalars(select(ModelVersion.id).order_by(ModelVersion.id.desc()).limit(limit))
    )


def get_version(session: Session, version_id: int) -> ModelVersion:
    """The version, or NotFound."""
    version = session.get(ModelVersion, version_id)
    if version is None:
        raise NotFound(f"model version {version_id} does not exist")
    return version


@dataclass(frozen=True)
class AnnotatorUsed:
    """An annotator whose labels a version learned from (a ModelVersionAnnotator row)."""

    annotator_id: int
    source: AnnotatorSource
    external_id: str
    n_labels: int
    weight: float
    banned_now: bool


#: Annotators a page lists per table: those with the most labels (a crowd of thousands
#: would be a page of thousands of rows); the table says how many it leaves out.
MAX_ANNOTATOR_ROWS = 200


def _first_page(rows: list[RowT], total: int | None) -> Page[RowT]:
    return Page(rows, int(total or 0), page=1, per_page=MAX_ANNOTATOR_ROWS)


def _used(used: ModelVersionAnnotator, annotator: Annotator) -> AnnotatorUsed:
    return AnnotatorUsed(
        used.annotator_id,
        annotator.source,
        annotator.external_id,
        used.n_labels,
        used.weight,
        annotator.banned_at is not None,
    )


def annotators_used(
    session: Session, version_id: int, *, not_in: int | None = None
) -> Page[AnnotatorUsed]:
    """The version's annotators (those the version ``not_in`` did not use, if given), with
    who they are and whether banned now: those with most labels (then by id), and how
    many in all."""
    used = ModelVersionAnnotator
    where: list[ColumnElement[bool]] = [used.model_version_id == version_id]
    if not_in is not None:
        other = aliased(ModelVersionAnnotator)
        where.append(
            ~select(other.annotator_id)
            .where(other.model_version_id == not_in, other.annotator_id == used.annotator_id)
            .exists()
        )
    total = session.scalar(select(func.count()).select_from(used).where(*where)) or 0
    rows = session.execute(
        select(used, Annotator)
        .join(Annotator, Annotator.id == used.annotator_id)
        .where(*where)
        .order_by(used.n_labels.desc(), used.annotator_id)
        .limit(MAX_ANNOTATOR_ROWS)
    ).all()
    return _first_page([_used(u, a) for u, a in rows], total)


def annotators_in_both(
    session: Session, a: int, b: int
) -> Page[tuple[AnnotatorUsed, AnnotatorUsed]]:
    """The annotators versions ``a`` and ``b`` both learned from, each as ``a`` and as ``b``
    used them: those with most labels in ``a`` (then by id), and how many in all."""
    in_a, in_b = aliased(ModelVersionAnnotator), aliased(ModelVersionAnnotator)
    both = (in_b.annotator_id == in_a.annotator_id) & (in_b.model_version_id == b)
    total = session.scalar(
        select(func.count()).select_from(in_a).join(in_b, both).where(in_a.model_version_id == a)
    )
    rows = session.execute(
        select(in_a, in_b, Annotator)
        .join(in_b, both)
        .join(Annotator, Annotator.id == in_a.annotator_id)
        .where(in_a.model_version_id == a)
        .order_by(in_a.n_labels.desc(), in_a.annotator_id)
        .limit(MAX_ANNOTATOR_ROWS)
    ).all()
    return _first_page([(_used(ua, who), _used(ub, who)) for ua, ub, who in rows], total)


def make_current(session: Session, version_id: int) -> ModelVersion:
    """Make the version the current one, in the caller's transaction (flushes only).

    NotFound if it does not exist; Conflict if it was never published (no
    ``published_at`` or no heatmaps), or if another version was made current at
    the same moment (the database's partial unique index refused the second).
    A version already current is left as it is. A version with no informativeness
    scores of its own (they are kept for the current version only) clears the bands
    (:func:`app.services.informativeness.clear_scores`).
    """
    version = get_version(session, version_id)
    has_heatmaps = session.scalar(select(exists().where(Artefact.model_version_id == version_id)))
    if version.published_at is None or not has_heatmaps:
        raise Conflict(
            f"model version {version_id} was never published (it has no heatmaps): "
            "only a published version can be made current"
        )
    if version.is_current:
        return version
    try:
        with session.begin_nested():
            # Clear first and flush: the partial unique index allows one current row at a time.
            session.execute(
                update(ModelVersion).where(ModelVersion.is_current).values(is_current=False)
            )
            session.flush()
            session.execute(
                update(ModelVersion).where(ModelVersion.id == version_id).values(is_current=True)
            )
            session.flush()
    except IntegrityError:
        raise Conflict(
            "another model version was made current at the same moment; reload and try again"
        ) from None
    has_scores = session.scalar(
        select(exists().where(TrajectoryInformativeness.model_version_id == version_id))
    )
    if not has_scores:
        # The bands belong to the current model: a version made current again without
        # scores of its own leaves the active hand-out balanced until the next learn.
        informativeness.clear_scores(session)
    session.refresh(version)
    return version


def request_evaluation(session: Session, version_id: int) -> int | None:
    """Queue an ``evaluate_model`` job for the version; None if one is already queued or running.

    NotFound if the version does not exist.
    """
    get_version(session, version_id)
    return jobs.enqueue(session, EVALUATE_KIND, {"model_version_id": version_id})
