"""Former path of :mod:`vbitools.modelling.symbolic` (kept for one release; importing it warns)."""

from vbitools._moved import alias_module

alias_module(__name__)
