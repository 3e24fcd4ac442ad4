"""``python -m pipeline.cli``: the racepath command line."""

import sys

from pipeline.cli import main

sys.exit(main())
