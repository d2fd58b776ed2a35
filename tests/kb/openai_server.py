"""A tiny OpenAI-compatible /v1/embeddings server on 127.0.0.1 for tests (real HTTP, no mocks)."""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

DIM = 8


def fake_vector(text: str) -> list[float]:
    """A deterministic, text-dependent vector (not normalised: the client must normalise)."""
    digest = hashlib.sha256(text.encode()).digest()
    return [float(b) - 127.5 for b in digest[:DIM]]


@contextmanager
def embeddings_server(status: int = 200, body: Any = None) -> Iterator[dict[str, Any]]:
    """Serve POST /v1/embeddings; yields {"url", "requests"} where requests records what arrived."""
    requests: list[dict[str, Any]] = []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 (http.server naming)
            length = int(self.headers.get("Content-Length", "0"))
            payload = json.loads(self.rfile.read(length))
            requests.append({"path": self.path, "auth": self.headers.get("Authorization"), "json": payload})
            if status != 200:
                data = json.dumps({"error": {"message": "boom"}}).encode()
            elif body is not None:
                data = json.dumps(body).encode()
            else:
                items = [
                    {"object": "embedding", "index": i, "embedding": fake_vector(t)}
                    for i, t in enumerate(payload["input"])
                ]
                items.reverse()  # servers may answer out of order: the client sorts by index
                data = json.dumps({"object": "list", "data": items, "model": payload["model"]}).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *args: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield {"url": f"http://127.0.0.1:{server.server_address[1]}/v1", "requests": requests}
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
