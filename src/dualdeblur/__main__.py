"""``python -m dualdeblur``: the ``dualdeblur`` command (:func:`dualdeblur.cli.main`)."""

import sys

from .cli import main

sys.exit(main())
