"""The ``ct-pin`` command line (:func:`ct_pin.cli.main.main`)."""

from ct_pin.cli.main import main

__all__ = ["main"]
