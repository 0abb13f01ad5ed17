"""``python -m study.cli``: the same as the ``pom-study`` script."""

import sys

from study.cli import main

sys.exit(main())
