"""Bounds shared by path, query and body parameters: what the database can hold."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path
from pydantic import AfterValidator, Field

# Defined with the tables (a service bounds a job's seed by it too); the API's bounds name it here.
from app.models.base import MAX_ROW_ID as MAX_ROW_ID
from app.services.text import refuse_control_characters

#: A row id in a request body (a JSON field): 1 … :data:`MAX_ROW_ID`, else a 422.
RowId = Annotated[int, Field(ge=1, le=MAX_ROW_ID)]
#: A row id in a path.
RowIdPath = Annotated[int, Path(ge=1, le=MAX_ROW_ID)]

#: The shape of a dataset id (a room's or a trajectory's, ``bedroom-0007-t03``), as
#: planit.world.spec.Identifier checks it on import and ``DATASET_ID`` stores it.
DATASET_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"
DATASET_ID_MAX = 64

#: A dataset id in a path.
DatasetIdPath = Annotated[
    str, Path(min_length=1, max_length=DATASET_ID_MAX, pattern=DATASET_ID_PATTERN)
]

#: Free text that must hold no control character (NUL, newline, DEL …), e.g. an id
#: a crowd platform sends: a 422 names the first one.
PlainText = Annotated[str, AfterValidator(refuse_control_characters)]
