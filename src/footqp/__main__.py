"""``python -m footqp``: the same as the ``footqp`` command."""

import sys

from .cli import main

sys.exit(main())
