"""A package's public names imported when first used (PEP 562), so that a command loads only the
modules it runs: ``fieldplan plan`` no calibration or physics, ``fieldplan --help`` none."""

from __future__ import annotations

import importlib
import sys


def exports(package: str, modules: dict):
    """The module ``__getattr__`` and ``__dir__`` of a package whose public names live in its
    modules.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    modules : dict of str to tuple of str
        Each module (relative to the package) and the public names it holds.

    Returns
    -------
    getattr, dir : callable
        For the package's ``__getattr__`` and ``__dir__``; a name is imported from its module on
        first use and kept in the package's namespace.

    Examples
    --------
    >>> import fieldplan
    >>> getattr_, dir_ = exports("fieldplan", {"angles": ("wrap_mpi_pi_upper",)})
    >>> getattr_("wrap_mpi_pi_upper").__module__
    'fieldplan.angles'
    >>> "wrap_mpi_pi_upper" in dir_()
    True
    """
    home = {name: module for module, names in modules.items() for name in names}
    namespace = sys.modules[package].__dict__         # the package, importing itself

    def getattr_(name):
        module = home.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = namespace[name] = getattr(importlib.import_module(f"{package}.{module}"), name)
        return value

    def dir_():
        return sorted(set(namespace) | set(home))

    return getattr_, dir_
