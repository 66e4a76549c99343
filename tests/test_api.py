"""The public API: lazy top-level names, a light ``import footqp``, documented objects."""

from __future__ import annotations

import subprocess
import sys

import pytest

import footqp


@pytest.mark.parametrize("name", [n for n in footqp.__all__ if n != "__version__"])
def test_every_exported_name_resolves_and_is_documented(name):
    obj = getattr(footqp, name)
    assert obj.__doc__ and obj.__doc__.strip(), f"footqp.{name} has no docstring"


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute"):
        footqp.not_a_thing  # noqa: B018


def test_import_footqp_is_light():
    code = ("import sys, footqp; print(sorted(m for m in ('numpy', 'scipy', 'cvxpy', "
            "'clarabel', 'osqp', 'qpsolvers', 'matplotlib', 'pandas', 'dask') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
