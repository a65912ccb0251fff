"""``python -m pendabsorb.cli``: the ``pendabsorb`` command."""

import sys

from . import main

sys.exit(main())
