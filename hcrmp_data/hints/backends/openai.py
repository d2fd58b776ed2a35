"""Any OpenAI-compatible chat-completions server (vLLM, llama.cpp server, Ollama, OpenAI) over httpx.

One POST ``{base_url}/chat/completions`` per sample (``n=1``, the sample's seed passed along), with a
per-request timeout, retries with exponential backoff on 429 and 5xx (honouring ``Retry-After``), at
most ``concurrency`` requests in flight, and the wall-clock latency of the successful attempt. The
API key is read from ``OPENAI_API_KEY`` at call time and only ever put in the Authorization header:
it is in no config, artifact, summary, log line or error message.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from hcrmp_data.hints.backends import Reply, Request
from hcrmp_data.hints.config import OpenAIConfig

KEY_ENV = "OPENAI_API_KEY"
RETRY_STATUS = frozenset({429, 500, 502, 503, 504})


def _scrub(text: str, key: str | None) -> str:
    return text.replace(key, "***") if key else text


class OpenAIBackend:
    """Chat completions with retries and a concurrency limit; failures become ``transport_error`` replies."""

    name = "openai"

    def __init__(self, config: OpenAIConfig, temperature: float = 0.7) -> None:
        self.config = config
        self.temperature = temperature
        self.model = config.model
        self.retries = 0  # retried attempts in this backend's lifetime (bench and tests read it)
        self._lock = threading.Lock()

    def complete(self, requests: Sequence[Request]) -> list[Reply]:
        """One chat completion per hint request, ``concurrency`` at a time, replies in request order."""
        return self._post_all([(r.prompt, r.seed) for r in requests])

    def chat(self, prompt: str, seed: int) -> Reply:
        """One chat completion of ``prompt`` (llm-reward's reflection step), with the same retries."""
        return self._post_all([(prompt, seed)])[0]

    def _post_all(self, prompts: Sequence[tuple[str, int]]) -> list[Reply]:
        import httpx

        from hcrmp_data.hints.prompts import messages

        key = os.environ.get(KEY_ENV) or None
        headers = {"Content-Type": "application/json"}
        if key:
            headers["Authorization"] = f"Bearer {key}"
        url = self.config.base_url.rstrip("/") + "/chat/completions"
        limits = httpx.Limits(max_connections=self.config.concurrency,
                              max_keepalive_connections=self.config.concurrency)
        with httpx.Client(timeout=self.config.timeout_s, limits=limits, headers=headers) as client:

            def one(item: tuple[str, int]) -> Reply:
                prompt, seed = item
                body = {"model": self.config.model, "messages": messages(prompt), "temperature": self.temperature,
                        "max_tokens": self.config.max_tokens, "n": 1, "seed": seed}
                return self._call(client, url, body, key)

            with ThreadPoolExecutor(max_workers=self.config.concurrency) as pool:
                return list(pool.map(one, prompts))

    def _call(self, client: Any, url: str, body: dict[str, Any], key: str | None) -> Reply:
        import httpx

        error = "no attempt"
        for attempt in range(self.config.max_retries + 1):
            if attempt:
                with self._lock:
                    self.retries += 1
            start = time.perf_counter()
            wait = self.config.backoff_s * (2 ** attempt)
            try:
                response = client.post(url, json=body)
            except httpx.TimeoutException:
                error = f"timeout after {self.config.timeout_s} s"
            except httpx.HTTPError as exc:
                error = _scrub(f"{type(exc).__name__}: {exc}", key)
            else:
                latency = (time.perf_counter() - start) * 1000.0
                if response.status_code == 200:
                    return _reply(response, latency)
                error = f"HTTP {response.status_code}"
                if response.status_code not in RETRY_STATUS:
                    return Reply(text=None, latency_ms=latency, transport_error=error)
                retry_after = response.headers.get("Retry-After")
                if retry_after:
                    try:
                        wait = max(wait, float(retry_after))
                    except ValueError:
                        pass
            if attempt < self.config.max_retries:
                time.sleep(wait)
        return Reply(text=None, latency_ms=float("nan"),
                     transport_error=f"{error} after {self.config.max_retries + 1} attempts")


def _reply(response: Any, latency_ms: float) -> Reply:
    """The first choice's content and token usage; an unexpected body is a reply with no text."""
    try:
        data = response.json()
        text = data["choices"][0]["message"]["content"]
        usage = data.get("usage") or {}
    except (ValueError, KeyError, IndexError, TypeError) as exc:
        return Reply(text=None, latency_ms=latency_ms, transport_error=f"unexpected reply body ({type(exc).__name__})")
    if not isinstance(text, str):
        text = None
    return Reply(text=text, latency_ms=round(latency_ms, 3), prompt_tokens=_int(usage.get("prompt_tokens")),
                 completion_tokens=_int(usage.get("completion_tokens")))


def _int(value: Any) -> int | None:
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None
