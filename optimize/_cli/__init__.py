"""The ``deployjax`` subcommands of the optimize package, registered through the
``deployjax.commands`` entry point (``optimize._cli:register``): only the command
line imports this package, and `optimize` itself never does."""

from ._minimum import add_minimum
from ._optimize import add_optimize
from ._trade import add_trade


def register(commands, context) -> None:
    """Add ``minimum``, ``optimize`` and ``trade`` to the ``deployjax`` command line."""
    for add in (add_optimize, add_trade, add_minimum):
        add(commands, context)
