"""adamorph: unified human -> humanoid motion retargeting (the AdaMorph paper, with real data).

The library is layered along the data's path: ``motion`` (readers, body model, features) ->
``robots`` (registry, kinematics) -> ``teacher`` / ``model`` -> outputs (``io``, metrics, viewer).
The CLI in ``adamorph_cli`` is a thin layer over it.
"""

__version__ = "0.1.0"
