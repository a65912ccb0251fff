"""The multiple-scales (MST) columns of one run, chunk by chunk, paying for the solution once.

The modulation equations are solved once on the run's whole grid
(:func:`pendabsorb.perturbation.modulate`) and each chunk evaluates the series on its own samples
(pointwise in t: the assembled columns are those of one ``solve`` on the whole grid); status,
message and validity come from the assembled columns in :meth:`MSTStream.finish`
(docs/engine.md).  A refused request or a failure of the engine becomes a message of the run,
never an exception of the page.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from . import mst_case

MST_KEYS = ("phi", "dphi", "u", "du", "a1", "a2")


class MSTStream:
    """The MST columns of the request ``req`` on the grid ``t``.

    Attributes
    ----------
    all : dict or None
        The run's columns ``phi, dphi, u, du, a1, a2`` (NaN until a chunk filled them), or None
        when there is no MST solution (``message`` says why).
    message : str
    validity : list of str
    findings : list of pendabsorb.perturbation.validity.Finding
    """

    def __init__(self, req, t: np.ndarray):
        from .. import perturbation

        self.all, self.message, self.validity, self.findings = None, "", [], []
        self._mod = None
        try:
            refused = mst_case.refusal(req.model, req.resonance, req.order, req.ordering)
            if refused is not None:  # never a derivation of minutes inside a page's run
                raise refused
            self._mod = perturbation.modulate(req.params, model=req.model, resonance=req.resonance, t=t,
                                              ordering=dict(req.ordering) or None, order=req.order)
        except ParameterError as exc:
            self.message = f"perturbation: {exc}"
            return
        except Exception as exc:  # the engine's own failure must not take the page down
            self.message = f"perturbation engine failed: {type(exc).__name__}: {exc}"
            return
        self.all = {k: np.full(t.shape[0], np.nan) for k in MST_KEYS}

    def chunk(self, i0: int, i1: int) -> dict | None:
        """The columns on samples ``[i0, i1)`` (views of the run's columns), or None."""
        if self._mod is not None:
            try:
                cols = self._mod.columns(i0, i1)
            except Exception as exc:  # the engine's own failure must not take the page down
                self._mod, self.all = None, None
                self.message = f"perturbation engine failed: {type(exc).__name__}: {exc}"
                return None
            finite = True
            for k in MST_KEYS:
                v = cols[k]
                self.all[k][i0:i1] = v
                if k in ("phi", "dphi", "u", "du") and finite and not np.all(np.isfinite(v)):
                    finite = False
            if not finite:
                self.message = "perturbation solution failed: the modulation equations blew up (amplitudes not finite)"
        return {k: v[i0:i1] for k, v in self.all.items()} if self.all is not None else None

    def finish(self):
        """``(columns or None, message, validity, findings)`` of the whole run (after its last chunk)."""
        if self._mod is not None:
            self.findings = list(self._mod.findings(self.all))
            status, msg, self.validity = self._mod.assess(self.all, self.findings)
            self.message = f"perturbation solution failed: {msg}" if status == "failed" else ""
        return self.all, self.message, self.validity, self.findings
