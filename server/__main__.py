"""``python -m server``: the ``ocqs`` command (plan, serve, view)."""

import sys

from .cli import main

sys.exit(main())
