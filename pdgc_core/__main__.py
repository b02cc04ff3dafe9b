"""``python -m pdgc_core``: the ``pdgc`` command line."""

import sys

from pdgc_core.cli import main

if __name__ == "__main__":
    sys.exit(main())
