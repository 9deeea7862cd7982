"""The package root: every advertised name resolves, and docstrings exist for public callables."""

import importlib
import inspect

import pytest

import omniloc


@pytest.mark.parametrize("name", omniloc.__all__)
def test_root_export_resolves_and_is_documented(name):
    obj = getattr(omniloc, name)
    home = importlib.import_module(f"omniloc.{omniloc._EXPORTS[name]}")
    assert getattr(home, name) is obj  # the root gives the object its module defines, not a copy
    if inspect.isclass(obj) or inspect.isfunction(obj):
        assert obj.__module__.startswith("omniloc."), f"omniloc.{name} is not omniloc's own"
    if callable(obj):
        assert inspect.getdoc(obj), f"omniloc.{name} has no docstring"


def test_unknown_name_raises_attribute_error():
    with pytest.raises(AttributeError):
        omniloc.no_such_thing  # noqa: B018


@pytest.mark.parametrize("package, homes", [
    ("omniloc.render", {"render": "renderer", "Frame": "renderer"}),
    ("omniloc.control", {"Drive": "motors", "advance": "motors", "Odometry": "odometry", "dead_reckon": "odometry"}),
])
def test_packages_that_import_their_compiled_modules_on_use_still_give_every_name(package, homes):
    pkg = importlib.import_module(package)
    for name in pkg.__all__:
        assert name in dir(pkg), f"{package}.{name} missing from dir()"
        obj = getattr(pkg, name)
        if name in homes:  # the object its compiled module defines
            assert obj is getattr(importlib.import_module(f"{package}.{homes[name]}"), name)
    with pytest.raises(AttributeError):
        getattr(pkg, "no_such_thing")
