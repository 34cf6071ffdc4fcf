"""The system's headless Chromium through Playwright for Python (the test and the bench drive the page).

Only the Python package is used (``pip install playwright``); its own browser download
(``playwright install``) is never needed: the Debian ``chromium`` package is launched instead, offline.
"""

from __future__ import annotations

from pathlib import Path

CHROMIUM = Path("/usr/bin/chromium")
#: Headless, and nothing that phones home (no QUIC, sync, component updates or background requests).
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync")
PLAYWRIGHT_PIN = "playwright==1.66.0"
INSTALL = (f"install them with: apt-get install -y chromium (as root; Debian) and .venv/bin/python -m pip install "
           f"{PLAYWRIGHT_PIN} (the Python package only: never run 'playwright install', the system Chromium is used)")


def missing() -> str | None:
    """Why the browser cannot be driven here (what to install), or None."""
    if not CHROMIUM.is_file():
        return f"{CHROMIUM} is absent; {INSTALL}"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return f"playwright (Python) is not installed; {INSTALL}"
    return None


def launch(pw):
    """A headless Chromium browser of a started ``sync_playwright()``."""
    return pw.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
