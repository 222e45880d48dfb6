"""``robots add FILE --name NAME``: guess a body map from body names and write a starter file.

The guess is a starting point to edit, not a finished map: names like hip/knee/ankle/shoulder/
elbow/wrist/pelvis/torso/head with left/right markers (left_, l_, _l, Left, ...) are matched along
the kinematic tree; the file is validated by loading it before it is returned.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from pathlib import Path

from adamorph.errors import InputError
from adamorph.robots.assets import compile_model, fetch_network_model, guess_format
from adamorph.robots.draft import draft_robot_toml
from adamorph.robots.registry import default_robots_dir, load_robot_file
from adamorph.robots.spec import NETWORK_SOURCES, AssetSpec, RobotSpecError
from adamorph.robots.tree import KinematicTree, tree_from_model

# Keywords per SMPL part, in priority order; "first" picks the body nearest the root among the
# matches (joint centre of a multi-link joint), "last" the deepest (the distal link).
PART_KEYWORDS: dict[str, tuple[tuple[str, ...], str]] = {
    "hip": (("hip", "thigh", "uglut"), "first"),
    "knee": (("knee", "shank", "shin", "calf", "kfe"), "first"),
    "ankle": (("ankle", "ank", "talus", "foot", "faa"), "last"),
    "shoulder": (("shoulder", "sho", "upper_arm", "clav"), "first"),
    "elbow": (("elbow", "lower_arm", "forearm", "el"), "first"),
    "wrist": (("wrist", "hand", "wr"), "last"),
}
CENTRE_KEYWORDS: dict[str, tuple[str, ...]] = {
    "spine3": ("torso", "chest", "trunk", "utorso"),
    "head": ("head", "neck"),
}
def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[_\W\d]+", name.lower()) if t]


def body_side(name: str) -> str | None:
    """'left'/'right' from markers such as left_, l_, _L, Left, or None for the centre."""
    tokens = _tokens(name)
    if "left" in tokens or "l" in tokens or name.lower().endswith("left"):
        return "left"
    if "right" in tokens or "r" in tokens or name.lower().endswith("right"):
        return "right"
    return None


def _matches(name: str, keywords: tuple[str, ...]) -> bool:
    low, tokens = name.lower(), _tokens(name)
    return any((kw in tokens) if len(kw) <= 3 else (kw in low) for kw in keywords)


def guess_body_map(tree: KinematicTree) -> tuple[dict[str, str], dict[str, str]]:
    """(SMPL joint -> body, side -> foot body) from body names; the root body is the pelvis."""
    names = tree.body_names
    body_map = {"pelvis": names[tree.root_body]}
    feet: dict[str, str] = {}
    for side in ("left", "right"):
        sided = [b for b in range(1, tree.nbody) if body_side(names[b]) == side]
        for part, (keywords, pick) in PART_KEYWORDS.items():
            hits = next(([b for b in sided if _matches(names[b], (kw,))] for kw in keywords
                         if any(_matches(names[b], (kw,)) for b in sided)), [])
            if hits:
                body_map[f"{side}_{part}"] = names[hits[0] if pick == "first" else hits[-1]]
        foot = body_map.get(f"{side}_ankle")
        if foot is None:  # deepest body on that side below the hip
            leg = [b for b in sided if b > tree.body_id(body_map.get(f"{side}_hip", names[sided[0]]))] if sided else []
            foot = names[leg[-1]] if leg else None
        if foot is None:
            raise RobotSpecError(f"cannot guess a {side} foot body from the body names")
        feet[side] = foot
    centre = [b for b in range(1, tree.nbody) if body_side(names[b]) is None and b != tree.root_body]
    for joint, keywords in CENTRE_KEYWORDS.items():
        hits = [b for b in centre if _matches(names[b], keywords)]
        if hits:
            body_map[joint] = names[hits[-1]]
    return body_map, feet


def _root_body_name(model_path: Path, fmt: str) -> str:
    """The first body under the world (the floating base) before any free joint is added."""
    model = compile_model(model_path, fmt, root_body="", add_free_joint=False)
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
        model = compile_model(model_path, fmt, root)
        body_map, feet = guess_body_map(tree_from_model(model))
    except InputError as exc:  # name the user's file in every message
        if str(exc).startswith((str(given), str(model_path))):
            raise
        raise RobotSpecError(f"{given}: {exc} (write the robot file by hand: see robots/README.md)") from None
    asset = asset or AssetSpec(package="", path=str(model_path), format=fmt)
    text = draft_robot_toml(name, model, asset, root, body_map, feet, maker, licence,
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
        draft = Path(scratch) / path.name
        draft.write_text(text)
        load_robot_file(draft)  # raises RobotSpecError if the guess does not load
        os.replace(draft, path)
