"""Where the HTML templates and static assets live, and the Jinja2 environment."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

from fastapi.templating import Jinja2Templates


def asset_dir(name: str) -> Path:
    """``templates/`` or ``static/`` beside the packages (a checkout) or in the working directory.

    A checkout or an editable install finds them next to ``app/``; an installed
    wheel (the Docker image) finds them in its working directory.
    """
    for base in (Path(__file__).resolve().parent.parent, Path.cwd()):
        if (base / name).is_dir():
            return base / name
    raise FileNotFoundError(f"no {name}/ directory beside the code or in {Path.cwd()}")


templates = Jinja2Templates(directory=asset_dir("templates"))


@lru_cache(maxsize=64)
def static_url(path: str) -> str:
    """``/static/PATH?v=HASH``: a path on this origin, new whenever the file changes."""
    digest = hashlib.sha256((asset_dir("static") / path).read_bytes()).hexdigest()[:10]
    return f"/static/{path}?v={digest}"


templates.env.globals["static_url"] = static_url
