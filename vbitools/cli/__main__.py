"""``python -m vbitools.cli``: the ``vbitools`` command."""

import sys

from vbitools.cli.main import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
