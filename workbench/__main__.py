"""``python -m workbench``: the command line (:func:`workbench.app.cli.main`)."""

import sys

from workbench.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
