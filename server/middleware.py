"""Pure ASGI middleware: the API keys, the request size limit and the last-resort error guard."""

from __future__ import annotations

import logging
import uuid

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .services.auth import OWNER_SCOPE_KEY, ApiKeys, bearer_token, is_public
from .services.robots import CURRENT_OWNER

log = logging.getLogger("ocqs.server")


class RequireApiKey:
    """With keys set, every request but the public paths needs ``Authorization: Bearer KEY``:
    401 without one, 403 for a wrong one; the caller's key id goes into the scope
    (``OWNER_SCOPE_KEY``) for the store. Without keys it lets everything through.

    Outside the size limit (an unknown caller's body is not read) and inside CORS (preflights
    carry no key, and 401s get CORS headers).
    """

    def __init__(self, app: ASGIApp, keys: ApiKeys):
        self.app = app
        self.keys = keys

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.keys.enabled or is_public(scope["path"]):
            await self.app(scope, receive, send)
            return
        header = next((v for k, v in scope["headers"] if k == b"authorization"), None)
        token = bearer_token(header.decode("utf-8", "surrogateescape") if header is not None else None)
        if token is None:
            await JSONResponse({"detail": "this service needs an API key: send the header 'Authorization: Bearer KEY'"},
                               401, headers={"WWW-Authenticate": "Bearer"})(scope, receive, send)
            return
        owner = self.keys.owner(token)
        if owner is None:
            await JSONResponse({"detail": "this API key is not accepted by the service"}, 403,
                               headers={"WWW-Authenticate": 'Bearer error="invalid_token"'})(scope, receive, send)
            return
        # The key id for the store (in the scope) and for the robot registry's resolver,
        # which the planner asks while it validates the request (a context variable).
        reset = CURRENT_OWNER.set(owner)
        try:
            await self.app({**scope, OWNER_SCOPE_KEY: owner}, receive, send)
        finally:
            CURRENT_OWNER.reset(reset)


class BodySizeLimit:
    """413 for a request body over ``max_bytes``, before anything parses it.

    The declared ``Content-Length`` is checked first; the body actually received is counted
    too (a chunked body declares no length, a lying client may declare a wrong one). The body
    is read whole, up to the limit, and handed on to the application unchanged.
    """

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = None
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await JSONResponse({"detail": "invalid Content-Length header"}, 400)(scope, receive, send)
                    return
        if declared is not None and declared > self.max_bytes:
            await self._too_large(declared, scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return  # the client left before sending its body: nobody to answer
            body = message.get("body", b"")
            size += len(body)
            if size > self.max_bytes:
                await self._too_large(size, scope, receive, send, at_least=True)
                return
            chunks.append(body)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _too_large(self, size: int, scope: Scope, receive: Receive, send: Send, at_least: bool = False) -> None:
        detail = (f"request body of {'more than ' if at_least else ''}{size} bytes is over this server's limit "
                  f"of {self.max_bytes} bytes")
        await JSONResponse({"detail": detail}, 413, headers={"Connection": "close"})(scope, receive, send)


class ErrorGuard:
    """Last resort: any exception that escaped the application is logged (with its traceback,
    in the server's log only) and answered with a 500 carrying a clean JSON message.

    A handler registered for ``Exception`` would do the answering too, but Starlette re-raises
    the exception after it, so the server would print the traceback a second time and an
    in-process test client would raise it; this middleware ends it here.
    """

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception:
            error_id = uuid.uuid4().hex[:12]
            log.exception("internal error %s on %s %s", error_id, scope.get("method"), scope.get("path"))
            if not started:
                await JSONResponse({"detail": f"internal server error (id {error_id}); see the server's log"},
                                   500)(scope, receive, send)
