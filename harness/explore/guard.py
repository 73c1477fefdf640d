"""What the page's server takes from a request, checked where it enters (issue 29, section 2).

A browser running the page sends only what its controls hold; anything else posted to the
server is a crafted or broken request, and gets HTTP 400 (or 404, 413) with at most one log
line, never a traceback:

* ``install(app)``: before Dash sees a POST to /_dash-update-component, its body is parsed
  (JSON, or gzip'd JSON as Dash's renderer may send, at most MAX_BODY bytes either way) and
  checked against the callback it names: a known server callback, its inputs and states by id
  and property, as many outputs as it has, changedPropIds among its inputs.  Unknown
  component-suite paths are 404.  Any other error is one line (and HTTP 500).
* ``checked(*kinds)``: every callback's arguments checked by kind (a slider's number in its
  range, a typed text of bounded length, a choice, the design the page posts, a ride-job id)
  before the callback runs.

Written by hand: Dash has no schema for its callback requests (its own checks assume the
renderer's well-formed bodies), and a dozen kinds of value do not need a schema library.
"""
from __future__ import annotations

import functools
import gzip
import io
import json
import math
import re
import sys
from typing import Callable, Iterable, Mapping, Optional

from werkzeug.exceptions import BadRequest, HTTPException, NotFound

MAX_BODY = 1 << 20            # bytes of a callback request, before and after gzip (the page's are < 4 kB)
MAX_TEXT = 200                # characters of a typed value (a road spec is the longest, ~60)
_BODY_KEYS = {"output", "outputs", "inputs", "state", "changedPropIds", "parsedChangedPropsIds"}


class BadPayload(BadRequest):
    """A request the page's own browser code would never send: HTTP 400, one log line."""

    def __init__(self, why: str):
        super().__init__(why)


def log(line: str) -> None:
    """The one line a refused or failed request gets on the server's stderr."""
    print(f"truckcab explore: {line}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------
# argument kinds: each checks one value and returns it (or raises BadPayload)
# ---------------------------------------------------------------------------


def number(lo: float = -math.inf, hi: float = math.inf, optional: bool = True) -> Callable:
    """A JSON number (not a bool) in [lo, hi]; None if optional."""
    def check(v, what):
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise BadPayload(f"{what}: {v!r:.60} is not a number in [{lo:g}, {hi:g}]")
        return v
    return check


def count(optional: bool = True) -> Callable:
    """n_clicks, n_intervals: an integer >= 0 (JSON numbers are doubles: below 2**53)."""
    def check(v, what):
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2 ** 53:
            raise BadPayload(f"{what}: {v!r:.60} is not a count")
        return v
    return check


def text(max_len: int = MAX_TEXT, optional: bool = True) -> Callable:
    """A typed value: a string of at most max_len characters (a number is taken as its text)."""
    def check(v, what):
        if v is None and optional:
            return None
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            v = repr(v)
        if not isinstance(v, str) or len(v) > max_len:
            raise BadPayload(f"{what}: not a text of at most {max_len} characters")
        return v
    return check


def choice(values: Iterable, optional: bool = True) -> Callable:
    allowed = tuple(values)

    def check(v, what):
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (str, int, float)) or v not in allowed:
            raise BadPayload(f"{what}: {v!r:.60} is not one of the page's choices")
        return v
    return check


def token(pattern: str = r"[0-9a-z]{1,40}", optional: bool = True) -> Callable:
    """An id the server or the page made (a ride job, a page's client id)."""
    rx = re.compile(pattern)

    def check(v, what):
        if v is None and optional:
            return None
        if not isinstance(v, str) or not rx.fullmatch(v):
            raise BadPayload(f"{what}: {v!r:.60} is not an id this page makes")
        return v
    return check


def record(fields: Mapping[str, Callable], optional: bool = True) -> Callable:
    """A JSON object with exactly these keys, each checked by its kind."""
    def check(v, what):
        if v is None and optional:
            return None
        if not isinstance(v, dict) or set(v) != set(fields):
            raise BadPayload(f"{what}: not the page's record of {', '.join(fields)}")
        return {k: kind(v[k], f"{what}.{k}") for k, kind in fields.items()}
    return check


def checked(*kinds: Callable) -> Callable:
    """Decorator for a callback: its positional arguments, in order, checked by ``kinds``
    before it runs (a bad one: BadPayload, HTTP 400)."""
    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args):
            if len(args) != len(kinds):
                raise BadPayload(f"{fn.__name__}: {len(args)} values for {len(kinds)} inputs")
            return fn(*(kind(a, f"{fn.__name__} input {i + 1}") for i, (kind, a) in enumerate(zip(kinds, args))))
        return wrapper
    return deco


# ---------------------------------------------------------------------------
# the request as a whole
# ---------------------------------------------------------------------------


def _n_outputs(spec: str) -> int:
    return len(spec[2:-2].split("...")) if spec.startswith("..") and spec.endswith("..") else 1


def check_body(body: object, callback_map: Mapping[str, dict]) -> None:
    """A /_dash-update-component body as the page's renderer sends it for one of its server
    callbacks, or BadPayload saying what is wrong."""
    if not isinstance(body, dict):
        raise BadPayload("the body is not a JSON object")
    extra = set(body) - _BODY_KEYS
    if extra:
        raise BadPayload(f"unknown keys {sorted(extra)!r:.80}")
    out = body.get("output")
    cb = callback_map.get(out) if isinstance(out, str) else None
    if cb is None or not callable(cb.get("callback")):
        raise BadPayload(f"output {out!r:.80}: no such callback")
    for key, declared in (("inputs", cb["inputs"]), ("state", cb.get("state") or [])):
        got = body.get(key, [] if key == "state" else None)
        if got is None and key == "state":
            got = []
        if not isinstance(got, list) or len(got) != len(declared):
            raise BadPayload(f"{key}: {len(declared)} values expected")
        for item, want in zip(got, declared):
            if not (isinstance(item, dict) and item.get("id") == want["id"]
                    and item.get("property") == want["property"] and set(item) <= {"id", "property", "value"}):
                raise BadPayload(f"{key}: expected {want['id']}.{want['property']}")
    outs = body.get("outputs")
    outs = outs if isinstance(outs, list) else [outs]
    if len(outs) != _n_outputs(out) or not all(isinstance(o, dict) and isinstance(o.get("id"), str)
                                               and isinstance(o.get("property"), str) for o in outs):
        raise BadPayload("outputs: not the callback's outputs")
    names = {f"{i['id']}.{i['property']}" for i in cb["inputs"]}
    for key in ("changedPropIds", "parsedChangedPropsIds"):
        changed = body.get(key, [])
        if not isinstance(changed, list) or not all(isinstance(c, str) and c in names for c in changed):
            raise BadPayload(f"{key}: not among the callback's inputs")


def read_body(data: bytes, encoding: str) -> object:
    """The request body as JSON (gunzipped if so encoded), at most MAX_BODY bytes; BadPayload."""
    if "gzip" in encoding:
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as f:
                data = f.read(MAX_BODY + 1)
        except (OSError, EOFError, ValueError):
            raise BadPayload("the body is not gzip") from None
        if len(data) > MAX_BODY:
            raise BadPayload(f"the body is over {MAX_BODY} bytes")
    try:
        return json.loads(data)
    except (ValueError, RecursionError):
        raise BadPayload("the body is not JSON") from None


def reraise(exc: Exception):
    """Dash's on_error for every callback: the exception goes on to the server's one-line answer
    (install), instead of Dash printing it first."""
    raise exc


def install(app) -> None:
    """The request checks and the one-line error answers on the Dash app's Flask server."""
    from flask import request
    server = app.server
    server.config["MAX_CONTENT_LENGTH"] = MAX_BODY
    update_path = app.config.routes_pathname_prefix + "_dash-update-component"
    suites = app.config.routes_pathname_prefix + "_dash-component-suites/"

    @server.before_request
    def _check_request() -> Optional[object]:
        if request.path == update_path and request.method == "POST":
            check_body(read_body(request.get_data(cache=True), request.headers.get("Content-Encoding", "")),
                       app.callback_map)
        return None

    @server.errorhandler(Exception)
    def _one_line(exc):
        if isinstance(exc, HTTPException):
            if (exc.code or 0) >= 400:
                log(f"{request.method} {request.path[:100]}: {exc.code} {exc.description}"[:300])
            return exc
        from dash.exceptions import DependencyException
        if isinstance(exc, DependencyException) and request.path.startswith(suites):     # an unknown file
            log(f"{request.method} {request.path[:100]}: 404 not a file of the page")
            return NotFound("not a file of the page")
        log(f"{request.method} {request.path[:100]}: internal error (a bug in TruckCab): "
            f"{type(exc).__name__}: {str(exc)[:200]}")
        return "internal error", 500
