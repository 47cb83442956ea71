"""What the dashboard's OpenAPI schema says beyond what FastAPI writes from the routes: every
answer a route can give (:data:`ANSWERS`, the routes' ``responses=``), the protocols' names,
integer bounds as integers, and the methods of a path (a 405's ``Allow``)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute

from rehabarm.apps.server import messages as m

__all__ = ["ANSWERS", "answers", "describe", "file_answer", "methods"]

_BOUNDS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")

#: Every answer but a route's success, described once (the routes' ``responses=``).
ANSWERS: dict[int, dict[str, Any]] = {
    204: {"description": "no frame: no session runs"},
    401: {"model": m.Error, "description": "the access token is missing or wrong (--token)"},
    403: {
        "model": m.Error,
        "description": "a foreign Host or Origin, or a POST or PUT without X-Rehabarm-Request: 1",
    },
    404: {"model": m.Error, "description": "no such subject, session, protocol, command or file"},
    409: {
        "model": m.Error,
        "description": "refused in the current state: a pseudonym taken, a session running (or "
        "none), a command the safety supervisor refuses, a subject with no workspace",
    },
    413: {"model": m.Error, "description": "a request body over 1 MiB"},
    422: {"model": m.Error, "description": "a value out of bounds or of the wrong type (named)"},
    503: {"model": m.Error, "description": "the session database cannot be used"},
}


def answers(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The ANSWERS of `codes`, for a route's ``responses=``."""
    return {code: ANSWERS[code] for code in codes}


def file_answer(*media_types: str) -> dict[int | str, dict[str, Any]]:
    """A 200 answer that is a file of one of `media_types`."""
    binary = {"schema": {"type": "string", "format": "binary"}}
    return {200: {"description": "the file", "content": {t: binary for t in media_types}}}


def methods(app: FastAPI, path: str) -> list[str]:
    """The methods of every route of `path`."""
    found: set[str] = set()
    for route in app.routes:
        if isinstance(route, APIRoute) and route.path_regex.fullmatch(path):
            found |= route.methods or set()  # (an APIRoute's are never None)
    return sorted(found)


def describe(app: FastAPI, protocols: Iterable[str], commands: Iterable[str]) -> None:
    """Have ``app.openapi()`` write FastAPI's schema with its whole-number bounds as integers
    (FastAPI's schema model makes them floats: 2^63 as 9.223372036854776e18, which a test
    generator misread as more than 2^63), the names of the protocols (known at start) and the
    operator's commands."""
    default = app.openapi
    names, verbs = sorted(protocols), list(commands)

    def openapi() -> dict[str, Any]:
        schema = default()
        _whole_bounds(schema)
        start = schema["components"]["schemas"]["SessionStart"]["properties"]["protocol"]
        start["enum"] = names
        command = schema["paths"]["/api/sessions/current/{command}"]["post"]["parameters"][0]
        command["schema"]["enum"] = verbs
        return schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to extend the schema


def _whole_bounds(node: Any) -> None:
    if isinstance(node, dict):
        for key, value in node.items():
            if key in _BOUNDS and isinstance(value, float) and value.is_integer():
                node[key] = int(value)
            else:
                _whole_bounds(value)
    elif isinstance(node, list):
        for item in node:
            _whole_bounds(item)
