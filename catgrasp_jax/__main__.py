"""``python -m catgrasp_jax`` is the ``catgrasp`` command."""

import sys

from .cli import main

sys.exit(main())
