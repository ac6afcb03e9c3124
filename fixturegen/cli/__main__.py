"""`python -m fixturegen.cli ...`, the same as the `fixturegen` command."""

import sys

from .main import main

sys.exit(main())
