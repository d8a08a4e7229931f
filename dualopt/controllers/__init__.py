"""Control laws. Importing this package registers every controller."""

from dualopt.controllers import certainty  # noqa: F401  (registers CE laws)
from dualopt.controllers import dual  # noqa: F401
from dualopt.controllers import horizon  # noqa: F401  (dual-horizon, section 8.2)
from dualopt.controllers import optimal  # noqa: F401  (optimal-dual, issue 19)
