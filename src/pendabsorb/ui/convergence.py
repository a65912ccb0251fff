"""The page's convergence table: asked of the service (:mod:`pendabsorb.service.convergence`:
cached, a newer request supersedes the one in flight, in the helper processes) when the user
presses the view's button, and shown when the answer comes (docs/architecture.md step 7)."""

from __future__ import annotations

from ..errors import ParameterError
from ..service.convergence import ConvergenceRequest, ConvergenceService
from .text import in_words
from .views.convergence import ConvergenceView


class Convergence:
    """The session's convergence job and its view (``view``)."""

    def __init__(self, store, runner):
        self.store, self.runner = store, runner
        self.service = ConvergenceService(sync=runner.sync)
        self.view = ConvergenceView(self.compute)
        self.result = None  # the last ConvergenceResult shown

    def compute(self):
        """The table of the page's values now: each of orders 3, 4, 5 that is precomputed."""
        st, p = self.store.state, self.store.params
        if p is None:
            self.view.clear("No valid parameter set on the page.")
            return
        try:
            req = ConvergenceRequest(p, st.model, st.resonance, st.ordering())
        except ParameterError as exc:
            self.view.clear(in_words(exc))
            return
        self.view.clear("Computing: the full equations once (and settled), the perturbation solution at each order…")
        now = self.service.submit(req, lambda out: self.runner.post(self.apply, out))
        if now is not None:
            self.apply(now)

    def apply(self, out):
        """Show the service's answer ``out`` (a ConvergenceResult), in words when there is no table."""
        self.result = out
        if out.table is None:
            self.view.clear("Not computed: " + (in_words(out.error) if out.error is not None else out.message))
            return
        note = "" if out.request.params == self.store.params else "(for the values at the click; they changed since.)"
        self.view.show(out.table, " ".join(x for x in (out.message, note) if x))

    def cancel(self):
        self.service.cancel()
