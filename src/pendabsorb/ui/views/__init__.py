"""The dashboard's views: one :class:`panel.viewable.Viewer` per figure group.

Each view builds its figures and sources once per session (those below the first screen on first
use), defines ``__panel__``, and updates its ``ColumnDataSource.data`` in place, batched under
``pn.io.hold`` -- the browser only receives new numbers.  None computes anything: they draw what
the session's :class:`~pendabsorb.ui.store.DataStore` holds and the service answered.
"""

from .controls import Controls
from .downloads import Downloads
from .equations import Equations
from .info import Info
from .mechanism import Mechanism
from .phase import PhasePortraits
from .resonance import ResonanceView
from .time_histories import TimeHistories

__all__ = ["Controls", "Downloads", "Equations", "Info", "Mechanism", "PhasePortraits", "ResonanceView",
           "TimeHistories"]
