"""USD adapter: reading meshes, envelopes and schema settings; writing override layers.

Importing this package registers the ``DentFairAPI`` schema plug-in, which must happen before
any stage is opened in the process (worker processes import it too).
"""

from .schema import register_schema

register_schema()

from .errors import DentFairInputError  # noqa: E402
from .schema import ENVELOPE_PRIMVAR, SCHEMA_NAME, apply_api, has_api  # noqa: E402

__all__ = ["DentFairInputError", "ENVELOPE_PRIMVAR", "SCHEMA_NAME", "apply_api", "has_api",
           "register_schema"]
