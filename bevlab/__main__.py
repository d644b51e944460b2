"""``python -m bevlab``: the ``bevlab`` command (:func:`bevlab.cli.main`)."""

import sys

from bevlab.cli import main

sys.exit(main())
