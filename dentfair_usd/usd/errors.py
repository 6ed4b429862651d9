"""The USD adapter's name for :class:`dentfair_usd.errors.DentFairInputError`.

The class lives outside this package so the command line can catch it without importing
``pxr`` (which this package's import registers the schema with) before it starts its workers.
"""

from ..errors import DentFairInputError

__all__ = ["DentFairInputError"]
