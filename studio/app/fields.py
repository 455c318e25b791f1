"""Numbers typed into the page, checked where they enter the server.

A value outside its range is refused with a message to the client who typed it and the field is
put back on the last accepted value, so no thread ever sees it and no other client's page is
sent a number it cannot carry (a 20-digit seed broke every websocket once).
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Callable
from typing import Any

from studio.app.control import set_value
from studio.errors import StudioError


def whole_number(value: object, *, what: str, lo: int, hi: int) -> int:
    """`value` as an int in [lo, hi], or StudioError naming the field and the range."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        x = math.nan
    if not math.isfinite(x) or x != int(x) or not lo <= x <= hi:
        raise StudioError(f"{what} must be a whole number from {lo} to {hi}, got {value!r}")
    return int(x)


class CheckedNumber:
    """A viser number input holding only accepted values (`value`, an int)."""

    def __init__(
        self,
        handle: Any,
        *,
        what: str,
        lo: int,
        hi: int,
        notify: Callable[[str, str, Any], None],
    ) -> None:
        self.handle, self.what, self.lo, self.hi = handle, what, lo, hi
        self.value = whole_number(handle.value, what=what, lo=lo, hi=hi)

        @handle.on_update
        def _(e: Any) -> None:
            try:
                self.value = whole_number(handle.value, what=what, lo=lo, hi=hi)
            except StudioError as exc:
                set_value(handle, self.value)  # back on the last accepted value
                if getattr(e, "client_id", None) is not None:
                    notify(f"{what} not changed", str(exc), e.client_id)

    def set(self, value: int) -> None:
        self.value = whole_number(value, what=self.what, lo=self.lo, hi=self.hi)
        set_value(self.handle, self.value)


_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def plain(text: str) -> str:
    """Text a person typed (a note, a prompt, a name), shown as text in a markdown element:
    HTML escaped (never rendered: an `<img>` in a note fetched its src) and markdown quoted."""
    return _MARKDOWN.sub(r"\\\1", html.escape(str(text), quote=False)).replace("\n", "  \n")
