"""The registry of G-code dialects and :func:`write_program`."""

from __future__ import annotations

from types import MappingProxyType

from ..errors import PostError
from . import fanuc_g43_4, fanuc_g43_5, heidenhain_tcpm, linuxcnc_joint, linuxcnc_tcp, siemens_traori
from .program import ProgramData

#: name -> dialect object with ``.name``, ``.extension`` (no dot), ``.description``,
#: ``.assumptions`` and ``.render(program) -> str``.
DIALECTS = MappingProxyType({d.name: d for d in (
    linuxcnc_joint.DIALECT,
    linuxcnc_tcp.DIALECT,
    fanuc_g43_4.DIALECT,
    fanuc_g43_5.DIALECT,
    siemens_traori.DIALECT,
    heidenhain_tcpm.DIALECT,
)})


def get_dialect(name: str):
    """The dialect called ``name``.

    Raises
    ------
    PostError
        For an unknown name; the message lists the known dialects.
    """
    try:
        return DIALECTS[name]
    except (KeyError, TypeError):
        raise PostError(f"unknown G-code dialect {name!r}; known dialects: "
                        f"{', '.join(DIALECTS)}") from None


def write_program(program: ProgramData, dialect: str = "linuxcnc-joint", *, verify: bool = True) -> str:
    """Render ``program`` in ``dialect``; returns the program text.

    Parameters
    ----------
    program : ProgramData
    dialect : str
        A key of :data:`DIALECTS`.
    verify : bool
        Refuse (PostError) a program whose joints and tips/tool axes disagree by more
        than 1e-3 mm / 1e-3 deg under ``machine.forward``.
    """
    if not isinstance(program, ProgramData):
        raise PostError(f"program must be an orient_opt.post.ProgramData; received {type(program).__name__}")
    return get_dialect(dialect).render(program, verify=verify)
