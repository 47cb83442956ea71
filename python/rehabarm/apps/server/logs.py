"""The server's log lines, with the access token left out of every one.

Opening ``/?token=T`` puts the token in the request line that uvicorn's access log prints
(``GET /?token=T``), and a WebSocket's in uvicorn's error log. :class:`RedactToken`, a filter
on every handler of :func:`log_config` (uvicorn's own configuration, with the ``rehabarm`` and
root loggers added), replaces the value of any ``token`` query parameter, and the server's
token wherever it appears, by ``***`` before a line is written.
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any
from urllib.parse import quote, quote_plus

__all__ = ["REDACTED", "RedactToken", "log_config", "redact"]

REDACTED = "***"
_QUERY_TOKEN = re.compile(r"([?&;]token=)[^&;#\s\"']*", re.IGNORECASE)


def redact(text: str, token: str | None = None) -> str:
    """`text` with the value of each ``token=`` query parameter, and `token` itself (as typed
    or percent-encoded), replaced by ``***``."""
    text = _QUERY_TOKEN.sub(rf"\g<1>{REDACTED}", text)
    if token:
        for form in sorted({token, quote(token, safe=""), quote_plus(token)}, key=len)[::-1]:
            text = text.replace(form, REDACTED)
    return text


class RedactToken(logging.Filter):
    """A logging filter that redacts (:func:`redact`) a record's message, its arguments, its
    traceback and its stack; it drops nothing."""

    def __init__(self, token: str | None = None) -> None:
        super().__init__()
        self.token = token

    def filter(self, record: logging.LogRecord) -> bool:
        record.msg = self._clean(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(self._clean(a) for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: self._clean(v) for k, v in record.args.items()}
        if record.exc_info and not record.exc_text:
            record.exc_text = logging.Formatter().formatException(record.exc_info)
        if record.exc_text:
            record.exc_text = redact(record.exc_text, self.token)
        if record.stack_info:
            record.stack_info = redact(record.stack_info, self.token)
        return True

    def _clean(self, value: Any) -> Any:
        """A number as it is (for %d), anything else redacted as text if its text changes."""
        if isinstance(value, int | float):
            return value
        text = str(value)
        cleaned = redact(text, self.token)
        return value if cleaned == text else cleaned


def log_config(token: str | None) -> dict[str, Any]:
    """uvicorn's logging configuration with :class:`RedactToken` on every handler, and the
    ``rehabarm`` logger (INFO) and the root logger (WARNING) written by them too."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"redact": {"()": RedactToken, "token": token}}
    for handler in config["handlers"].values():
        handler["filters"] = [*handler.get("filters", []), "redact"]
    config["loggers"]["rehabarm"] = {"handlers": ["default"], "level": "INFO", "propagate": False}
    config["root"] = {"handlers": ["default"], "level": "WARNING"}
    return config
