"""In-process simulation engines and their Result."""

from .result import Result  # noqa: F401
