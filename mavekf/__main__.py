"""``python -m mavekf``: the same as the ``mavekf`` command (for a checkout or venv without the script on PATH)."""

import sys

from mavekf.cli import main

sys.exit(main())
