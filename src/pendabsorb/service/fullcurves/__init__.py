"""Full-equation curves and the Poincaré card as service calls, with no UI in them.

The page's full-equation overlay and its Poincaré/spectrum card reach the dynamics only
through here (docs/architecture.md, layering rules): :class:`FullCurveRequest` -> :func:`check` ->
:class:`FullCurveJob` (points reported as they finish, cancel, budget, caps) -> :class:`FullCurveResult`,
:func:`compare` with the multiple-scales curve, and :func:`section` for the card.
:class:`Runner` runs them off the caller's thread (inline when ``sync``).
"""

from __future__ import annotations

from .curve import (
                    ABBREV,
                    CURVE_VARY,
                    DEFAULT_POINTS,
                    METHODS,
                    POINTS,
                    STATUSES,
                    SYMBOL,
                    FullCurveJob,
                    FullCurveRequest,
                    FullCurveResult,
                    NotComputed,
                    NotForced,
                    OverCap,
                    SweepAsBranch,
                    check,
                    compare,
)
from .runner import Runner
from .section import section, spectrum_of

__all__ = ["ABBREV", "CURVE_VARY", "DEFAULT_POINTS", "METHODS", "POINTS", "STATUSES", "SYMBOL", "FullCurveJob",
           "FullCurveRequest", "FullCurveResult", "NotComputed", "NotForced", "OverCap", "Runner", "SweepAsBranch",
           "check", "compare", "section", "spectrum_of"]
