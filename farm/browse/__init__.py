"""``farm browse``: a static page (``OUT/browse/index.html``) to look through a release in a browser.

build     :func:`build.build_browser`: thumbnails, per-scene overlays and the page's data files
overlays  the pictures drawn in Python: thumbnails, mask / depth / damage-heat overlays, projected boxes
cli       ``add_parser(sub)`` / ``run(args)`` of the ``browse`` command
static/   the page itself (index.html, app.js, style.css), copied beside the data; no network, no server

The page opens from ``file://``: every data file is a ``<script>`` that hands its content to the page
(Chromium cannot ``fetch()`` files), so nothing needs a web server. See docs/browse.md.
"""

from __future__ import annotations

__all__ = ["build_browser"]


def build_browser(*args, **kwargs):
    from .build import build_browser as _build

    return _build(*args, **kwargs)
