"""``robots add FILE --name NAME``: guess a body map (``map_guess``), compose the robot file
(``robot_toml``) and write it as a starter file once it loads.

The guess is a starting point to review, not a finished map; the file is validated by loading it
before it is put in place.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from adamorph.errors import InputError
from dataclasses import replace

from adamorph.robots.assets import AssetError, compile_model, fetch_network_model, guess_format
from adamorph.robots.map_guess import guess_body_map
from adamorph.robots.robot_toml import compose_robot_toml
from adamorph.robots.registry import default_robots_dir, load_robot_file
from adamorph.robots.spec import NETWORK_SOURCES, AssetSpec, ModelEdits, RobotSpecError

# Bounds written into a starter whose model has massless or degenerate moving links (common in
# URDFs: fingers, sensor mounts), which MuJoCo refuses to compile.
STARTER_BOUNDS = ModelEdits(min_mass_kg=0.001, min_inertia_kg_m2=1e-6)
_DEGENERATE_INERTIA = ("mass and inertia of moving bodies", "inertia must have positive eigenvalues")
from adamorph.robots.tree import tree_from_model


def _compile_with_bounds(model_path: Path, fmt: str, root_body: str, add_free_joint: bool = True):
    """(model, edits): compiled as it is, or with ``STARTER_BOUNDS`` when MuJoCo refuses its
    link masses or inertias."""
    try:
        return compile_model(model_path, fmt, root_body, add_free_joint=add_free_joint), ModelEdits()
    except AssetError as exc:
        if not any(reason in str(exc) for reason in _DEGENERATE_INERTIA):
            raise
    return compile_model(model_path, fmt, root_body, add_free_joint=add_free_joint, edits=STARTER_BOUNDS), STARTER_BOUNDS


def _root_body_name(model_path: Path, fmt: str) -> str:
    """The first body under the world (the floating base) before any free joint is added."""
    model, _ = _compile_with_bounds(model_path, fmt, root_body="", add_free_joint=False)
    children = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0 and model.body_jntnum[b] > 0]
    children = children or [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if not children:
        raise RobotSpecError(f"{model_path}: model has no bodies")
    return model.body(children[0]).name


def network_asset(model: str) -> AssetSpec | None:
    """The asset of ``mujoco_menagerie:ROBOT[/ENTRY]`` or ``robot_descriptions:MODULE[/ATTRIBUTE]``
    (``ENTRY``: a Menagerie entry point such as ``g1_with_hands``; ``ATTRIBUTE``: a path attribute
    such as ``MJCF_PATH_WITH_HANDS`` or ``URDF_PATH``), or None for a file path."""
    source, sep, rest = model.partition(":")
    if not sep or source not in NETWORK_SOURCES:
        return None
    remote_name, _, remote_entry = rest.partition("/")
    if not remote_name:
        raise InputError(f"{model}: name a model after '{source}:'")
    fmt = "urdf" if remote_entry.startswith("URDF") else "mjcf"
    return AssetSpec(package="", path="", format=fmt, source=source, remote_name=remote_name, remote_entry=remote_entry)


def _menagerie_licence(asset: AssetSpec) -> str:
    import mujoco_menagerie  # noqa: PLC0415 (optional; already imported by the fetch)

    return str(mujoco_menagerie.get(asset.remote_name).license)


def write_starter_robot_file(
    model_path: Path | str,
    name: str,
    out_dir: Path | None = None,
    maker: str = "unknown",
    licence: str = "unknown",
) -> Path:
    """Inspect an MJCF/URDF, guess the map, write ``<out_dir>/<name>.toml`` and validate it.

    ``model_path`` is a file, or a network source (``network_asset``): the starter file then
    names that source, and loading it fetches the model (cached after the first time)."""
    given = model_path
    asset = network_asset(str(model_path))
    out_dir = Path(out_dir or default_robots_dir())
    if asset is not None:
        model_path, _ = fetch_network_model(asset.kind, asset.remote_name, asset.remote_entry, asset.format)
        if licence == "unknown" and asset.kind == "mujoco_menagerie":
            licence = _menagerie_licence(asset)
    model_path = Path(model_path).resolve()
    fmt = asset.format if asset is not None else guess_format(model_path)
    try:
        root = _root_body_name(model_path, fmt)
        model, edits = _compile_with_bounds(model_path, fmt, root)
        body_map, feet = guess_body_map(model, tree_from_model(model))
    except InputError as exc:  # name the user's file in every message
        if str(exc).startswith((str(given), str(model_path))):
            raise
        raise RobotSpecError(f"{given}: {exc} (write the robot file by hand: see robots/README.md)") from None
    asset = replace(asset or AssetSpec(package="", path=str(model_path), format=fmt), edits=edits)
    text = compose_robot_toml(name, model, asset, root, body_map, feet, maker, licence,
                             description=f"starter file from {given if asset.kind != 'file' else model_path.name}")
    path = out_dir / f"{name}.toml"
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        _validate_and_place(text, path)
    except InputError as exc:
        _remove_if_empty(out_dir, created)
        raise RobotSpecError(f"{given}: the guessed starter file does not load: {exc} "
                             f"(write the robot file by hand: see robots/README.md)") from None
    except BaseException:
        _remove_if_empty(out_dir, created)
        raise
    return path


def _remove_if_empty(directory: Path, created: bool) -> None:
    if created:
        with contextlib.suppress(OSError):
            directory.rmdir()  # fails (and is kept) unless empty


def _validate_and_place(text: str, path: Path) -> None:
    out_dir = path.parent
    # Validate in a scratch folder under the same name (the loader checks name == file stem),
    # then rename into place: a guess that does not load never leaves a file behind.
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".starter-") as scratch:
        candidate = Path(scratch) / path.name
        candidate.write_text(text)
        load_robot_file(candidate)  # raises RobotSpecError if the guess does not load
        os.replace(candidate, path)
