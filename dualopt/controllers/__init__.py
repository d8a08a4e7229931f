"""Control laws.

Importing this package registers the one-step laws (:mod:`~dualopt.controllers.certainty`,
:mod:`~dualopt.controllers.dual`, :mod:`~dualopt.controllers.dual_pp`). The multistep laws,
``dual-horizon`` (:mod:`~dualopt.controllers.horizon`, section 8.2) and ``optimal-dual``
(:mod:`~dualopt.controllers.optimal`), register when their module is imported: by
:func:`dualopt.registry.lookup` of their name or by :func:`dualopt.registry.load_all`, so a
run of a one-step law does not import the horizon kernel or the Bellman solver.
"""

from dualopt.controllers import certainty  # noqa: F401  (registers CE laws)
from dualopt.controllers import dual  # noqa: F401  (registers the dual laws, dual_pp's included)
