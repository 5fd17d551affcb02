"""``python -m cmfbo_cli``: the ``cmfbo`` command."""

import sys

from cmfbo_cli.main import main

sys.exit(main())
