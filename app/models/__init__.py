"""Typed SQLAlchemy 2 models. Importing this package registers every table on ``Base.metadata``."""

from app.models.admin import Admin
from app.models.api_key import ApiKey
from app.models.base import Base, utcnow
from app.models.crowd import (
    Annotator,
    Assignment,
    GoldSegment,
    LabelingSession,
    LabelSegment,
    LabelSubmission,
    TrajectoryLoad,
)
from app.models.enums import (
    AnnotatorSource,
    AssignmentStatus,
    EnvironmentCategory,
    JobStatus,
    LabelSource,
    SegmentLabel,
    SessionStatus,
)
from app.models.job import Job
from app.models.learning import ModelVersion, ModelVersionAnnotator, TrajectoryInformativeness
from app.models.media import Artefact, Video
from app.models.world import Environment, Trajectory

__all__ = [
    "Admin",
    "Annotator",
    "AnnotatorSource",
    "ApiKey",
    "Artefact",
    "Assignment",
    "AssignmentStatus",
    "Base",
    "Environment",
    "EnvironmentCategory",
    "GoldSegment",
    "Job",
    "JobStatus",
    "LabelSegment",
    "LabelSource",
    "LabelSubmission",
    "LabelingSession",
    "ModelVersion",
    "ModelVersionAnnotator",
    "SegmentLabel",
    "SessionStatus",
    "Trajectory",
    "TrajectoryInformativeness",
    "TrajectoryLoad",
    "Video",
    "utcnow",
]
