"""USD adapter: reading meshes, envelopes and schema settings; writing override layers.

Importing this package registers the ``DentFairAPI`` schema plug-in, which must happen before
any stage is opened in the process (worker processes import it too).

It also makes crate (``.usdc``) files read with ``pread`` instead of ``mmap`` unless the
environment says otherwise: a cache read frame by frame through ``mmap`` keeps every page it
touched resident, so the process's memory grows with the shot length (measured: 480 frames of
100k points, 650 MB of file pages), while ``pread`` keeps it flat. This takes effect if no
crate file was opened in the process before; ``USDC_USE_PREAD=0`` restores ``mmap``.
"""

import os

os.environ.setdefault("USDC_USE_PREAD", "1")

from .schema import register_schema  # noqa: E402

register_schema()

from .errors import DentFairInputError  # noqa: E402
from .schema import ENVELOPE_PRIMVAR, SCHEMA_NAME, apply_api, has_api  # noqa: E402

__all__ = ["DentFairInputError", "ENVELOPE_PRIMVAR", "SCHEMA_NAME", "apply_api", "has_api",
           "register_schema"]
