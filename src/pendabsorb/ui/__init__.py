"""The pendabsorb dashboard (Panel/Bokeh).  ``App().servable()`` builds one session's page."""

from .app import App
from .bokeh.preload import preload_stylesheets
from .state import LabState

__all__ = ["App", "LabState", "preload_stylesheets"]
