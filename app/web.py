"""Where the HTML templates and static assets live, and the Jinja2 environment."""

from __future__ import annotations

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
