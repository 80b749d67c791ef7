"""Access: API keys (``OCQS_API_KEYS``) and the refusal to serve other machines without them.

- No key set: the service is open, as it always was (fine on the loopback address).
- Keys set: every request but the public paths (:func:`is_public`) carries
  ``Authorization: Bearer KEY``: 401 without one, 403 for a key that is not one of them. A plan
  belongs to the key that made it: the store keeps the key's sha256 (:func:`key_id`, never
  the key) and each key sees its own plans only.
- Public paths: ``/health`` (for load balancers), and the page (``/`` and ``/static/*``: the
  same files for everyone, no plan in them); the page's own API calls need the key like any.
- ``ocqs serve`` refuses to bind a non-loopback address without keys, and to put the viewer
  (which has no access control: it shows every plan of the process) on one, unless
  ``OCQS_ALLOW_OPEN=1`` (:func:`exposure_problems`).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..config import Settings

OWNER_SCOPE_KEY = "ocqs.owner"  # where the middleware leaves the caller's key id in the ASGI scope


def key_id(key: str) -> str:
    """What the store keeps of a key: its sha256, hex."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


class ApiKeys:
    """The accepted keys, held as their sha256 digests."""

    def __init__(self, keys: list[str]):
        self._digests = [hashlib.sha256(k.encode("utf-8")).digest() for k in keys]

    @property
    def enabled(self) -> bool:
        return bool(self._digests)

    def owner(self, presented: str) -> str | None:
        """The key id of ``presented`` if it is an accepted key, else None.

        Digests of equal length compared with ``hmac.compare_digest``, against every key
        (no early exit), so the time taken says nothing about the keys.
        """
        digest = hashlib.sha256(presented.encode("utf-8", "surrogateescape")).digest()
        match = False
        for accepted in self._digests:
            match |= hmac.compare_digest(digest, accepted)
        return digest.hex() if match else None


def is_public(path: str) -> bool:
    """Paths served without a key: the health check and the page's static files."""
    return path in ("/health", "/") or path.startswith("/static/")


def bearer_token(authorization: str | None) -> str | None:
    """The token of an ``Authorization: Bearer TOKEN`` header, None for anything else."""
    if not authorization:
        return None
    scheme, _, token = authorization.strip().partition(" ")
    token = token.strip()
    return token if scheme.lower() == "bearer" and token else None


def is_loopback(host: str) -> bool:
    """True for addresses only this machine reaches: 127.0.0.0/8, ::1, localhost."""
    host = host.strip().strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def exposure_problems(settings: Settings) -> list[str]:
    """Why serving with these settings would expose plans to other machines (empty: it would not,
    or ``allow_open`` says so on purpose)."""
    if settings.allow_open:
        return []
    problems = []
    if not is_loopback(settings.host) and not settings.api_keys:
        problems.append(f"the service would listen on {settings.host} (reachable from other machines) with no "
                        "API key: anyone reaching it could plan and read every plan. Set OCQS_API_KEYS "
                        "(comma-separated keys), or OCQS_ALLOW_OPEN=1 to serve it open on purpose")
    if settings.viewer and not is_loopback(settings.viewer_host):
        problems.append(f"the viewer would listen on {settings.viewer_host}: it has no access control and shows "
                        "every plan of the process. Set OCQS_VIEWER_HOST=127.0.0.1 or OCQS_VIEWER=false, or "
                        "OCQS_ALLOW_OPEN=1 to serve it open on purpose")
    return problems


__all__ = ["OWNER_SCOPE_KEY", "ApiKeys", "bearer_token", "exposure_problems", "is_loopback", "is_public", "key_id"]
