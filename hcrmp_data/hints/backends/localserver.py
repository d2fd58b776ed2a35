"""A small OpenAI-compatible chat-completions server on 127.0.0.1, for benchmarks and tests.

It answers every POST ``/v1/chat/completions`` through a ``responder(index, body) -> (status,
headers, text)`` callable, so a caller scripts well-formed, malformed, 429 and 500 replies and
measures the openai backend over real HTTP without contacting any outside address.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

Responder = Callable[[int, dict[str, Any]], tuple[int, dict[str, str], str]]


def completion(content: str, prompt_tokens: int = 100, completion_tokens: int = 40) -> str:
    """A chat-completions response body whose first choice says ``content``."""
    return json.dumps({
        "id": "local", "object": "chat.completion", "model": "local",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens,
                  "total_tokens": prompt_tokens + completion_tokens},
    })


WELL_FORMED = json.dumps({
    "scenario_class": "merging", "critical_agents": [{"direction": "front", "criticality": "high"}],
    "weights": {"safety": 0.6, "efficiency": 0.25, "comfort": 0.15}, "rationale": "merge gap closing",
})


def well_formed(delay_s: float = 0.0) -> Responder:
    """A responder that waits ``delay_s`` (model time) and answers a valid hint."""

    def respond(index: int, body: dict[str, Any]) -> tuple[int, dict[str, str], str]:
        if delay_s:
            time.sleep(delay_s)
        return 200, {}, completion(WELL_FORMED)

    return respond


@contextmanager
def serve(responder: Responder) -> Iterator[tuple[str, list[dict[str, Any]]]]:
    """Run the server in a thread; yields (base_url up to /v1, list of (headers, body) it received)."""
    received: list[dict[str, Any]] = []
    lock = threading.Lock()

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def do_POST(self) -> None:  # noqa: N802  (http.server's naming)
            length = int(self.headers.get("Content-Length", 0))
            raw = self.rfile.read(length)
            try:
                body = json.loads(raw)
            except json.JSONDecodeError:
                body = {}
            with lock:
                index = len(received)
                received.append({"path": self.path, "headers": dict(self.headers), "body": body})
            if self.path.rstrip("/") != "/v1/chat/completions":
                status, headers, text = 404, {}, '{"error": "not found"}'
            else:
                status, headers, text = responder(index, body)
            data = text.encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            for key, value in headers.items():
                self.send_header(key, value)
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
            return

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/v1", received
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
