"""``python -m sprayplan`` is the ``sprayplan`` command."""

import sys

from sprayplan.cli import main

sys.exit(main())
