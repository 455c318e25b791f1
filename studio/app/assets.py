"""Static front-end assets (`web_assets/`: css, legend svgs), inlined into viser HTML blocks."""

from __future__ import annotations

import base64
from functools import cache
from importlib import resources


@cache
def text(name: str) -> str:
    return resources.files("web_assets").joinpath(name).read_text()


@cache
def data_uri(name: str) -> str:
    raw = resources.files("web_assets").joinpath(name).read_bytes()
    return "data:image/svg+xml;base64," + base64.b64encode(raw).decode()


def style() -> str:
    return f"<style>{text('studio.css')}</style>"


def legend_html(palette: str, lo: float, hi: float, unit: str, title: str) -> str:
    """A colour bar (palette `iron` or `turbo`) labelled from lo to hi [unit]."""
    mid = (lo + hi) / 2
    return (
        f'{style()}<div class="sn-legend" data-legend="{palette}"><b>{title}</b>'
        f'<img src="{data_uri(f"legend_{palette}.svg")}" alt="{palette} colour scale"/>'
        f'<div class="sn-scale"><span>{lo:.1f} {unit}</span><span>{mid:.1f}</span>'
        f"<span>{hi:.1f} {unit}</span></div></div>"
    )
