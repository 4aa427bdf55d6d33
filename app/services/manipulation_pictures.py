"""The manipulation model's pictures: one heat cloud per held attribute on a reference scene.

The learn job draws them (:func:`publish_clouds`) beside the navigation heatmaps
when the version has a manipulation model, and records them as artefacts of kind
:data:`CLOUD_KIND`, key the held attribute, so ``/models`` and the knowledge
graph list them as they list those. The scene is
:func:`planit.manipulation.reference.reference_scene`, the same for every
version; three pictures take about 0.2 s (docs/manipulation.md).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from app.models import Artefact
from app.services.manipulation_learning import version_pair_params
from app.services.room_maps import HEATMAP_DIR, write_atomically
from app.settings import Settings
from planit.manipulation.params import HELD_ATTRIBUTES

#: The artefact kind of a reference heat cloud (key: the held attribute).
CLOUD_KIND = "manipulation_cloud"


def cloud_path(version_id: int, held: str) -> str:
    """Where a version's reference heat cloud of ``held`` lives, relative to the media root."""
    return (Path(HEATMAP_DIR) / f"v{version_id}" / f"{CLOUD_KIND}-{held}.png").as_posix()


def publish_clouds(
    settings: Settings, version_id: int, parameters: dict[str, Any]
) -> list[Artefact]:
    """Draw the version's reference heat clouds (one per held attribute) under the media root;
    the rows that record them (not added to a session); none without a manipulation model."""
    from planit.manipulation.reference import reference_cloud
    from planit.world.draw import encode_png

    params = version_pair_params(parameters)
    if params is None:
        return []
    out = []
    for held in HELD_ATTRIBUTES:
        data = encode_png(reference_cloud(params, held))
        relative = cloud_path(version_id, held.value)
        write_atomically(settings.media_root / relative, data)
        out.append(
            Artefact(
                model_version_id=version_id,
                kind=CLOUD_KIND,
                key=held.value,
                path=relative,
                media_type="image/png",
                size_bytes=len(data),
                sha256=hashlib.sha256(data).hexdigest(),
            )
        )
    return out
