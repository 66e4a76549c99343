"""``python -m footqp.cli``: the same as the ``footqp`` command."""

import sys

from . import main

sys.exit(main())
