"""``python -m servogen.cli``: the same as the ``servogen`` command."""

import sys

from servogen.cli import main

sys.exit(main())
