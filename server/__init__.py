"""ocqs HTTP service: ``POST /plan`` and friends (FastAPI), on top of :mod:`planner`.

``create_app(settings)`` builds the application; ``ocqs serve`` runs it with uvicorn.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ocqs")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"

from .config import Settings  # noqa: E402
from .main import create_app, serve  # noqa: E402

__all__ = ["Settings", "__version__", "create_app", "serve"]
