"""``python -m sb3_ocean.cli``: the ``sb3-ocean`` command."""

import sys

from sb3_ocean.cli import main

sys.exit(main())
