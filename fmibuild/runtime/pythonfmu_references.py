"""The workaround for pythonfmu 0.7.0's reference counts (stdlib only; shipped in every pythonfmu FMU).

pythonfmu 0.7.0 releases its references to the slave class, the slave and its log queue once when
a Python exception reaches it and once more when the instance is freed; every entry point of
`slave_base.EyecosimSlave` therefore takes one extra reference to those three objects before an
exception leaves it (`balance_pythonfmu_references`), which keeps the counts exact instead of freeing
live objects.
"""
from __future__ import annotations

import sys
import sysconfig

__all__ = ["balance_pythonfmu_references"]


# References parked for pythonfmu when ctypes is unavailable (a C host cannot load extension
# modules such as _ctypes, because it loads libpython privately): two per exception, so that the
# stolen one never makes a parked object's count reach zero while the list still holds it. A daemon
# thread that never returns holds the list too, so interpreter finalization (which clears module
# globals but leaves daemon threads' frames alone) never releases the parked references.
_PARKED_REFERENCES: list = []
_KEEPER: list = []


def _park(objects) -> None:
    _PARKED_REFERENCES.extend(tuple(objects) * 2)
    if not _KEEPER:
        import threading

        def hold_forever(parked, never=threading.Event()):  # noqa: B008 (one Event per keeper, never set)
            never.wait()

        keeper = threading.Thread(target=hold_forever, args=(_PARKED_REFERENCES,), daemon=True,
                                  name="eyecosim-pythonfmu-references")
        keeper.start()
        _KEEPER.append(keeper)


def _incref_function():
    """Py_IncRef of the running libpython, or None where ctypes cannot be imported."""
    try:
        import ctypes
    except ImportError:
        return None
    try:
        return ctypes.pythonapi.Py_IncRef, ctypes.py_object
    except AttributeError:
        soname = sysconfig.get_config_var("INSTSONAME") or (
            f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0")
        try:
            return ctypes.PyDLL(soname).Py_IncRef, ctypes.py_object
        except (OSError, AttributeError):
            return None


def balance_pythonfmu_references(slave) -> None:
    """One reference each to what pythonfmu will release once too often (see the module docstring)."""
    objects = (type(slave), slave, slave.log_queue)
    found = _incref_function()
    if found is None:
        _park(objects)
        return
    incref, py_object = found
    for obj in objects:
        incref(py_object(obj))
