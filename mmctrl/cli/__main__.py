"""``python -m mmctrl.cli``: the ``mmctrl`` command line (:func:`mmctrl.cli.main`)."""

import sys

from . import main

sys.exit(main())
