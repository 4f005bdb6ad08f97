"""Structured logs: one JSON object per line on stdout, with the service's identity in each.

journald, `jq` and log shippers read JSON lines directly; fields passed as `extra={"fields":
{...}}` become keys of the line, so a decode error carries its key and reason as data.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from typing import Any


class JsonFormatter(logging.Formatter):
    """Formats a record as a JSON line: time (UTC, ISO 8601), level, service, message, fields."""

    def __init__(self, service: str, uas: str = "") -> None:
        super().__init__()
        self._identity = {"service": service, **({"uas": uas} if uas else {})}

    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "t": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
            + f".{int(record.msecs):03d}Z",
            "level": record.levelname.lower(),
            **self._identity,
            "logger": record.name,
            "msg": record.getMessage(),
        }
        fields = getattr(record, "fields", None)
        if isinstance(fields, dict):
            line.update(fields)
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def setup_logging(service: str, uas: str = "", level: str = "info") -> None:
    """Route the root logger to stdout as JSON lines; called once by each service's main."""
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(JsonFormatter(service, uas))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
