"""``python -m mmctrl``: the ``mmctrl`` command line (:func:`mmctrl.cli.main`)."""

import sys

from .cli import main

sys.exit(main())
