"""Services that answer later, from another thread, on every executor.

rclpy's Python executors await a coroutine callback, but rclpy 7.1's EventsExecutor (the
node's default) calls the callback and sends what it returns at once: an ``async def``
callback's coroutine would be sent as the response. Both send through the service's
``send_response(response, header)``; a service made by :func:`create_deferred_service`
sends a :class:`Deferred` response when it is completed instead, from whichever thread
completes it. The callback returns at once, so the executor goes on with everything else.
"""
from __future__ import annotations

import threading
from typing import Any, Callable

from rclpy.node import Node
from rclpy.service import Service


class Deferred:
    """A service response to come: a deferred service's callback returns one, and someone
    calls :meth:`complete` with the real response later (any thread, once)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._send: Callable[[Any], None] | None = None
        self._response: Any = None

    def _attach(self, send: Callable[[Any], None]) -> None:
        with self._lock:
            self._send, response = send, self._response
        if response is not None:
            send(response)

    def complete(self, response: Any) -> None:
        """Send ``response`` (now, or as soon as the executor has handed over the request's
        header)."""
        with self._lock:
            self._response, send = response, self._send
        if send is not None:
            send(response)


def create_deferred_service(node: Node, srv_type: type, name: str,
                            callback: Callable[[Any, Any], Any], **kwargs: Any) -> Service:
    """``node.create_service`` whose ``callback`` may return a :class:`Deferred` (or a
    response, sent at once as usual)."""
    service = node.create_service(srv_type, name, callback, **kwargs)
    send_now = service.send_response

    def send_response(response: Any, header: Any) -> None:
        if isinstance(response, Deferred):
            response._attach(lambda real: send_now(real, header))
        else:
            send_now(response, header)

    service.send_response = send_response  # both executors send through this attribute
    return service
