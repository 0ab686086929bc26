"""``python -m tau_haptics_ros``: the package's command line."""

import sys

from .cli import main

sys.exit(main())
