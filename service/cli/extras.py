"""The optional parts of the install (``pyproject.toml``'s extras) and the one-line error a command
gives when the extra it needs is not installed.

The base install is the solver and the commands built on it alone (verify, map, orient, check,
tensions, plot, audit, import, export); ``synth`` and ``campaign`` need the ``synth`` extra (casadi
for Ipopt), ``serve`` and ``worker`` the ``service`` extra. The modules listed are the ones the
extra brings whose absence the command would otherwise show as a traceback.
"""

from __future__ import annotations

import importlib

from service.cli.common import CliError

#: extra -> the top-level modules it installs that its commands import.
EXTRAS: dict[str, tuple[str, ...]] = {
    "synth": ("casadi",),
    "service": ("fastapi", "uvicorn", "huey", "sqlalchemy", "pydantic_settings", "fastapi_offline", "plotly"),
}


def require(extra: str, command: str) -> None:
    """Raise :class:`CliError` (exit status 2, one line) when a module of ``extra`` is missing."""
    for module in EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise  # the module is there but broken: a real error, not a missing extra
            raise CliError(
                f"`wfw {command}` needs the {extra} extra ({module} is not installed): "
                f"pip install 'wfw[{extra}]' (in a clone: pip install '.[{extra}]')"
            ) from None
