"""A small QP layer: problem and result types, and a registry of solver backends.

One module per backend (proxsuite_, osqp_, casadi_, daqp_, quadprog_, qpsolvers_); the
problem, result and backend interface in :mod:`controllers.qp.problem`. See there for the
problem form and the dual sign convention. Backends are built by name through
:func:`make_backend`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from controllers.exceptions import ConfigError
from controllers.qp.casadi_ import CasadiBackend
from controllers.qp.daqp_ import DaqpBackend
from controllers.qp.osqp_ import OsqpBackend
from controllers.qp.problem import QPBackend, QPProblem, QPResult, QPStatus
from controllers.qp.proxsuite_ import ProxsuiteBackend
from controllers.qp.qpsolvers_ import QPSOLVERS_PREFIX, QpsolversBackend
from controllers.qp.quadprog_ import QuadprogBackend

QP_BACKENDS: dict[str, Callable[..., QPBackend]] = {
    "proxsuite": ProxsuiteBackend,
    "osqp": OsqpBackend,
    "casadi": CasadiBackend,
    "daqp": DaqpBackend,
    "quadprog": QuadprogBackend,
}
"""Backends by name; ``"qpsolvers:<solver>"`` names are resolved by :func:`make_backend`."""


def backend_names() -> list[str]:
    """Every name :func:`make_backend` accepts on this machine."""
    import qpsolvers

    return list(QP_BACKENDS) + [QPSOLVERS_PREFIX + s for s in sorted(qpsolvers.available_solvers)]


def check_backend_name(name: str) -> None:
    """Raise :class:`ConfigError` unless ``name`` is a valid backend name (builds nothing)."""
    if name in QP_BACKENDS:
        return
    if name.startswith(QPSOLVERS_PREFIX):
        import qpsolvers

        if name[len(QPSOLVERS_PREFIX) :] in qpsolvers.available_solvers:
            return
    raise ConfigError(f"unknown QP backend {name!r}; valid names: {backend_names()}")


def make_backend(name: str, **opts: Any) -> QPBackend:
    """Build the backend ``name`` (see :func:`backend_names`) with solver options ``opts``."""
    check_backend_name(name)
    if name.startswith(QPSOLVERS_PREFIX):
        return QpsolversBackend(name[len(QPSOLVERS_PREFIX) :], **opts)
    return QP_BACKENDS[name](**opts)


__all__ = [
    "QPSOLVERS_PREFIX",
    "QP_BACKENDS",
    "CasadiBackend",
    "DaqpBackend",
    "OsqpBackend",
    "ProxsuiteBackend",
    "QPBackend",
    "QPProblem",
    "QPResult",
    "QPStatus",
    "QpsolversBackend",
    "QuadprogBackend",
    "backend_names",
    "check_backend_name",
    "make_backend",
]
