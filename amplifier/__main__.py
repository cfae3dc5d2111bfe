"""``python -m amplifier`` is ``hpa``."""

import sys

from amplifier.cli import main

sys.exit(main())
