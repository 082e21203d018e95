"""In-process simulation engines and their Result; :data:`~mixed_coord.sim.engines.ENGINES` names them.

:func:`mixed_coord.sim.engines.engine` validates a name; ``mixed_coord.sim.engine`` is the reference engine's module.
"""

from .engines import ENGINES  # noqa: F401
from .result import Result  # noqa: F401
