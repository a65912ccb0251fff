"""The dashboard for ``panel serve app/app.py``: the entry point is :mod:`pendabsorb.serving.app`."""
from pendabsorb.serving.app import page

page()
