"""In-process simulation engines and their Result; :data:`~mixed_coord.sim.engines.ENGINES` names them."""

from .engines import ENGINES, engine  # noqa: F401
from .result import Result  # noqa: F401
