"""optimize: design of parachute deployment systems, built on deployjax.

deployjax never imports this package; its command line finds the commands defined
here (``minimum``, ``optimize``, ``trade``) through the ``deployjax.commands`` entry
point. The public names are those of ``__init__.pyi``, loaded when first used
(lazy_loader, as deployjax's).
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach_stub(__name__, __file__)
