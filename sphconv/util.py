"""Small helpers shared by the registries and the configuration reader."""
from __future__ import annotations

import difflib


def did_you_mean(name, allowed) -> str:
    """Return ' (did you mean 'x'?)' for the closest allowed name, or ''."""
    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""
