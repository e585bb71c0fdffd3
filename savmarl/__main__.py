"""``python -m savmarl``: the ``savmarl`` command."""

import sys

from savmarl.cli import main

sys.exit(main())
