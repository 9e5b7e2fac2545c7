"""The error family crosses process boundaries (``star evaluate``'s workers) intact."""

from __future__ import annotations

import pickle
from pathlib import Path

from star_retarget.errors import StarDependencyError, StarInputError


def test_errors_survive_pickling() -> None:
    error = pickle.loads(pickle.dumps(StarInputError("clips/a.bvh", "line 3: bad value")))
    assert (error.path, error.cause, str(error)) == (
        Path("clips/a.bvh"),
        "line 3: bad value",
        f"{Path('clips/a.bvh')}: line 3: bad value",
    )
    dependency = pickle.loads(pickle.dumps(StarDependencyError("ufbx", "fbx")))
    assert str(dependency) == str(StarDependencyError("ufbx", "fbx"))


def test_a_missing_default_dependency_names_the_package() -> None:
    # ufbx is in the default install: no extra to name, the install itself is broken.
    assert str(StarDependencyError("ufbx", None)) == (
        "this needs the package 'ufbx': pip install 'ufbx'"
    )
    assert "star-retarget[render]" in str(StarDependencyError("moderngl", "render"))
