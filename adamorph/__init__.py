"""adamorph: unified human -> humanoid motion retargeting (the AdaMorph paper, with real data).

The library is layered along the data's path: ``motion`` (readers, body model, features) ->
``robots`` (registry, kinematics) -> ``teacher`` / ``model`` -> outputs (``io``, metrics, viewer).
The CLI in ``adamorph_cli`` is a thin layer over it.
"""

__version__ = "0.1.0"


def __getattr__(name: str):
    """``from adamorph import Retargeter``: imported on first use (it loads torch and MuJoCo)."""
    if name == "Retargeter":
        from adamorph.retarget import Retargeter  # noqa: PLC0415

        return Retargeter
    raise AttributeError(f"module 'adamorph' has no attribute {name!r}")
