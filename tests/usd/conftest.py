import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the ``stages`` helper module beside this file
from stages import write_mesh_stage  # noqa: E402


@pytest.fixture
def stage_path(tmp_path):
    """A small stage: one dented sheet mesh, DentFairAPI, envelope, 4 frames 1001-1004."""
    return write_mesh_stage(tmp_path / "shot.usda")
