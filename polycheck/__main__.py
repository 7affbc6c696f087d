"""``python -m polycheck``: the console script."""

import sys

from polycheck.cli import main

sys.exit(main())
