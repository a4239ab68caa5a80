"""``python -m qpsteer``: the ``qpsteer`` command line (:func:`qpsteer.cli.main`)."""

from __future__ import annotations

import sys

from qpsteer.cli import main

if __name__ == "__main__":
    sys.exit(main())
