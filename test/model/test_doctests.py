"""Run the doctests of every robot_2r.model module under plain pytest (and so under
`make test`), without needing --doctest-modules. Modules are discovered, so a new module's
examples are run as soon as it exists."""
from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import robot_2r.model

MODULES = ['robot_2r.model'] + sorted(
    f'robot_2r.model.{m.name}' for m in pkgutil.iter_modules(robot_2r.model.__path__))
# The core modules carry worked examples in their docstrings; they must not silently vanish.
WITH_EXAMPLES = {'robot_2r.model.arm', 'robot_2r.model.integrate', 'robot_2r.model.control',
                 'robot_2r.model.trajectory', 'robot_2r.model.simtime'}


def test_core_modules_discovered():
    assert WITH_EXAMPLES <= set(MODULES)


@pytest.mark.parametrize('name', MODULES)
def test_module_doctests_pass(name, capsys):
    module = importlib.import_module(name)
    result = doctest.testmod(module, verbose=False, report=True,
                             optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = capsys.readouterr().out
    assert result.failed == 0, f'{name}: {result.failed} doctest failures\n{report}'
    if name in WITH_EXAMPLES:
        assert result.attempted > 0, f'{name}: no doctest examples found'
