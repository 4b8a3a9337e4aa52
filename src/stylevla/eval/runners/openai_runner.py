"""Runner for any OpenAI-compatible chat endpoint (vLLM, LMDeploy, SGLang, Ollama, providers).

Design: the ``openai`` client with its own retries off; this runner retries errors worth retrying
(connection problems, timeouts, 408/409/429/5xx) with exponential backoff and jitter, and fails
at once on the others (400, 401, 404 ...). Failures of the endpoint rather than of the model
raise ``EndpointError``, which the prediction run never records as an answer
(``eval.run.run_predictions`` stops on it): authentication and permission refusals (401, 403)
and a missing model or route (404) at once, with ``fatal`` set; connection errors, timeouts and
the retryable statuses once the retries are spent. A token bucket shared by all threads of one runner
keeps the request rate under ``rate_limit`` requests/s. The image goes as a base64 data URL
content part before the prompt text; greedy decoding (temperature 0) by default. The API key is
read from the env var named by ``api_key_env`` at construction and kept out of ``settings``;
``secrets`` returns it so callers can redact it from anything they write.
"""

from __future__ import annotations

import os
import random
import threading
import time
from typing import Any

from stylevla.eval.runners.base import DEFAULT_API_KEY_ENV, Runner, RunnerContext, sample_messages
from stylevla.eval.samples import EvalSample

#: HTTP statuses worth retrying.
RETRY_STATUSES = frozenset({408, 409, 429, 500, 502, 503, 504})
#: Upper bound of one backoff wait (s).
MAX_BACKOFF_S = 30.0
#: HTTP statuses that mean every request will fail the same way (key, permission, model/route).
FATAL_STATUSES = {401: "authentication", 403: "permission", 404: "no such model or route"}


class EndpointError(RuntimeError):
    """The endpoint failed, not the model: no answer exists to score.

    ``fatal``: every further request would fail the same way (401/403/404), so a run stops at
    once; otherwise (unreachable, timeouts, 429/5xx after the retries) a run stops after a few in
    a row. ``status`` is the HTTP status where there was one."""

    def __init__(self, message: str, *, fatal: bool, status: int | None = None) -> None:
        super().__init__(message)
        self.fatal = fatal
        self.status = status


class TokenBucket:
    """Thread-safe token bucket: ``acquire`` blocks until a request may go (``rate`` per second,
    bursts of at most ``burst``)."""

    def __init__(self, rate: float, burst: float = 1.0) -> None:
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate}")
        self.rate = float(rate)
        self.burst = max(1.0, float(burst))
        self._tokens = self.burst
        self._last = time.monotonic()
        self._lock = threading.Lock()

    def acquire(self) -> None:
        while True:
            with self._lock:
                now = time.monotonic()
                self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
                self._last = now
                if self._tokens >= 1.0:
                    self._tokens -= 1.0
                    return
                wait = (1.0 - self._tokens) / self.rate
            time.sleep(wait)


def _retryable(exc: BaseException) -> bool:
    import openai

    if isinstance(exc, openai.APIConnectionError | openai.APITimeoutError):
        return True  # APITimeoutError is a subclass, listed for clarity
    if isinstance(exc, openai.APIStatusError):
        return exc.status_code in RETRY_STATUSES
    return False


def _endpoint_error(exc: BaseException, base_url: str, api_key_env: str) -> EndpointError | None:
    """``exc`` of the ``openai`` client as an ``EndpointError`` (None: not the endpoint's fault,
    e.g. a 400 for one request)."""
    import openai

    if isinstance(exc, openai.APIStatusError):
        status = exc.status_code
        text = " ".join(str(getattr(exc, "message", "") or exc).split())[:200]
        if status in FATAL_STATUSES:
            hint = (
                f"; check the key in ${api_key_env} (--api-key-env)"
                if status in (401, 403)
                else "; check --base-url and the model name"
            )
            return EndpointError(
                f"{base_url} refused the request with HTTP {status} "
                f"({FATAL_STATUSES[status]}): {text}{hint}",
                fatal=True,
                status=status,
            )
        if status in RETRY_STATUSES:
            return EndpointError(
                f"{base_url} answered HTTP {status}: {text}", fatal=False, status=status
            )
        return None
    if isinstance(exc, openai.APITimeoutError):
        return EndpointError(f"{base_url} did not answer in time ({exc})", fatal=False)
    if isinstance(exc, openai.APIConnectionError):
        cause = exc.__cause__ or exc
        return EndpointError(
            f"cannot connect to {base_url}: {type(cause).__name__}: {cause}"[:300], fatal=False
        )
    return None


class OpenAIRunner(Runner):
    """``openai:NAME`` at ``base_url``; see the module docstring."""

    def __init__(
        self,
        model: str,
        base_url: str,
        api_key_env: str = DEFAULT_API_KEY_ENV,
        *,
        temperature: float = 0.0,
        max_tokens: int = 1024,
        top_p: float | None = None,
        seed: int | None = None,
        timeout: float = 120.0,
        max_retries: int = 4,
        backoff: float = 1.0,
        rate_limit: float | None = None,
        system: str | None = None,
    ) -> None:
        from openai import OpenAI

        settings: dict[str, Any] = {
            "model": model,
            "base_url": base_url,
            "api_key_env": api_key_env,
            "temperature": temperature,
            "max_tokens": max_tokens,
            "top_p": top_p,
            "seed": seed,
            "timeout": timeout,
            "max_retries": max_retries,
            "backoff": backoff,
            "rate_limit": rate_limit,
            "system": system,
        }
        super().__init__(f"openai:{model}", settings)
        self.model = model
        self._key = os.environ.get(api_key_env) or ""
        self._client = OpenAI(
            base_url=base_url, api_key=self._key or "EMPTY", timeout=timeout, max_retries=0
        )
        self._bucket = TokenBucket(rate_limit) if rate_limit else None
        self._retries = max(0, int(max_retries))
        self._backoff = float(backoff)

    def secrets(self) -> list[str]:
        return [self._key] if self._key else []

    def _request(self, messages: list[dict[str, Any]]) -> dict[str, Any]:
        s = self.settings
        req: dict[str, Any] = {
            "model": self.model,
            "messages": messages,
            "temperature": s["temperature"],
            "max_tokens": s["max_tokens"],
        }
        if s["top_p"] is not None:
            req["top_p"] = s["top_p"]
        if s["seed"] is not None:
            req["seed"] = s["seed"]
        return req

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        """One chat completion with retries; the first choice's content ('' if none).
        ``EndpointError`` when the endpoint, not the model, failed (module docstring)."""
        request = self._request(messages)
        attempt = 0
        while True:
            attempt += 1
            self._set_attempts(attempt)
            if self._bucket is not None:
                self._bucket.acquire()
            try:
                response = self._client.chat.completions.create(**request)
            except Exception as exc:
                if attempt > self._retries or not _retryable(exc):
                    endpoint = _endpoint_error(
                        exc, self.settings["base_url"], self.settings["api_key_env"]
                    )
                    if endpoint is not None:
                        raise endpoint from exc
                    raise
                wait = min(MAX_BACKOFF_S, self._backoff * 2 ** (attempt - 1))
                time.sleep(wait * (0.5 + random.random() / 2))
                continue
            if not response.choices:
                return ""
            return response.choices[0].message.content or ""

    def predict(self, sample: EvalSample) -> str:
        return self.predict_messages(sample_messages(sample, self.settings["system"]))

    def close(self) -> None:
        self._client.close()


def from_spec(name: str, context: RunnerContext, **settings: Any) -> OpenAIRunner:
    """``openai:NAME`` for the runner registry (``eval.runners``); needs a base URL."""
    if not context.base_url:
        raise ValueError("openai: models need a base URL (--base-url)")
    return OpenAIRunner(
        name, base_url=context.base_url, api_key_env=context.api_key_env, **settings
    )
