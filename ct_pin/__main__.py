"""``python -m ct_pin``: the ``ct-pin`` command line (:func:`ct_pin.cli.main.main`)."""

import sys

from ct_pin.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
