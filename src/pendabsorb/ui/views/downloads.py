"""The page's downloads: the run's curves (CSV), its parameters (JSON), the time plots (PNG)."""

from __future__ import annotations

import io
import json

import numpy as np
import panel as pn

from ...errors import ParameterError
from ...model.parameters import export_dict, tidy


class Downloads(pn.viewable.Viewer):
    """Three download buttons over the session's last run (``store.result``, ``store.params``)."""

    def __init__(self, store):
        super().__init__()
        self._store = store
        self.dl_csv = pn.widgets.FileDownload(callback=lambda: io.StringIO(self.csv_text()),
                                              filename="pendabsorb_curves.csv", label="curves (CSV)",
                                              color="light", css_classes=["dl-csv"])
        self.dl_json = pn.widgets.FileDownload(callback=lambda: io.StringIO(self.json_text()),
                                               filename="pendabsorb_parameters.json", label="parameters (JSON)",
                                               color="light", css_classes=["dl-json"])
        self.dl_png = pn.widgets.FileDownload(callback=lambda: io.BytesIO(self.png_bytes()),
                                              filename="pendabsorb_time_histories.png", label="plots (PNG)",
                                              color="light", css_classes=["dl-png"])

    def __panel__(self):
        return pn.Column(self.dl_csv, self.dl_json, self.dl_png)

    def csv_text(self) -> str:
        """The current curves as CSV (header row, one row per sample)."""
        res = self._store.result
        if res is None:
            return "t\n"
        cols = {"t": res.full["t"], "phi": res.full["phi"], "dphi": res.full["dphi"], "u": res.full["u"],
                "du": res.full["du"]}
        if res.mst is not None:
            cols.update({f"{k}_mst": v for k, v in res.mst.items()})
        if res.locked is not None:
            cols.update({f"{k}_locked": v for k, v in res.locked.items()})
        buf = io.StringIO()
        arr = np.column_stack([np.asarray(v, float) for v in cols.values()])
        buf.write(",".join(cols) + "\n")
        np.savetxt(buf, arr, delimiter=",", fmt="%.10g")
        return buf.getvalue()

    def json_text(self) -> str:
        """The parameters as ``pendabsorb simulate --params FILE`` reads them, each number to 12
        significant digits (``C1 = 0.015``, not the ``0.015000000000000003`` of ε² ĉ₁ I)."""
        if self._store.params is None:
            raise ParameterError("parameters", None, "a valid parameter set")
        return json.dumps(tidy(export_dict(self._store.params, self._store.state.model)), indent=2)

    def png_bytes(self) -> bytes:
        """φ(t) and u(t) (numerical and MST) rendered server side as a PNG."""
        from ..png import render_time_histories

        return render_time_histories(self._store.result, self._store.params, self._store.state.model)
