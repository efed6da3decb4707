"""optimize: design of parachute deployment systems, built on deployjax.

deployjax never imports this package; its command line finds the commands defined
here through the ``deployjax.commands`` entry point.
"""

from ._constraints import CONSTRAINTS as CONSTRAINTS
from ._constraints import constraint_margins as constraint_margins
from ._minimum import DESIGN_VARIABLES as DESIGN_VARIABLES
from ._minimum import MinimumDesign as MinimumDesign
from ._minimum import minimum_design as minimum_design
