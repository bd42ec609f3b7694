"""``python -m ct_pin``: the ``ct-pin`` command line (:func:`ct_pin.cli.main.entry`)."""

from ct_pin.cli.main import entry

if __name__ == "__main__":
    entry()
