"""Find a robot description among the unpacked asset files and compile it into a ``mujoco.MjModel``.

MJCF files are compiled as they are. URDF files are edited in memory only (the installed package is
never touched): ``package://`` and relative mesh paths become absolute, a ``<mujoco>`` extension
keeps visuals and fixed links, and a free root joint is added so every robot has the same
floating-base layout.
"""

from __future__ import annotations

from adamorph.errors import InputError

import importlib
import os
import re
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import mujoco

from adamorph.robots import collada
from adamorph.robots.spec import AddedFrame, ModelEdits  # noqa: F401 (re-exported for the compile API)


class AssetError(InputError):
    """The asset package or file is missing or does not compile."""


ASSETS_DIR_ENV = "ADAMORPH_ASSETS_DIR"
_INSTALL_HINT = "run ./install.sh, or scripts/install_assets.py on the downloaded archives (see robots/README.md)"


def assets_dir() -> Path:
    """Where scripts/install_assets.py unpacks the asset wheels: ``$ADAMORPH_ASSETS_DIR`` or
    ``<sys.prefix>/share/adamorph/assets``."""
    env = os.environ.get(ASSETS_DIR_ENV)
    return Path(env) if env else Path(sys.prefix) / "share" / "adamorph" / "assets"


def locate_asset(package: str, relative_path: str) -> Path:
    """Absolute path of ``relative_path`` inside the asset distribution ``package``.

    Paths are relative to the distribution's install root (site-packages for a wheel, which
    also covers data outside an importable module, e.g. ``cmeel.prefix/...``). The unpacked
    copy in ``assets_dir()/<package>`` comes first; a pip-installed distribution of that name
    (an older venv) is the fallback.
    """
    folder = assets_dir() / re.sub(r"[-_.]+", "-", package).lower()
    path = folder / relative_path
    if path.is_file():
        return path
    try:
        dist = distribution(package)
    except PackageNotFoundError:
        dist = None
    if dist is not None:
        installed = Path(str(dist.locate_file(relative_path)))
        if installed.is_file():
            return installed
    if folder.is_dir() or dist is not None:
        where = path if folder.is_dir() else installed
        raise AssetError(f"'{relative_path}' not found in asset package '{package}' ({where}): "
                         f"wrong version? {_INSTALL_HINT}")
    raise AssetError(f"asset package '{package}' is not installed (no {folder}): {_INSTALL_HINT}")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def fetch_menagerie_model(robot_name: str, entry: str = "") -> tuple[Path, Path]:
    """(MJCF path, model folder) of a MuJoCo Menagerie model through the optional
    ``mujoco-menagerie`` package, which downloads the folder on first use (or reads a local
    checkout named by ``MENAGERIE_ROOT``)."""
    try:
        import mujoco_menagerie  # noqa: PLC0415 (optional dependency)
    except ImportError:
        raise AssetError("asset.source 'mujoco_menagerie' needs the optional package: pip install mujoco-menagerie "
                         "(it downloads a model on first use, so that needs a network once)") from None
    try:
        robot = mujoco_menagerie.get(robot_name)
    except LookupError as exc:
        raise AssetError(f"mujoco_menagerie has no model '{robot_name}' ({_one_line(exc)})") from None
    try:
        path = Path(robot.xml(entry or robot.default_model))
    except LookupError as exc:  # unknown entry point: the message lists the valid ones
        raise AssetError(f"mujoco_menagerie '{robot_name}': {_one_line(exc)}") from None
    except Exception as exc:  # noqa: BLE001 - downloads fail in many ways (URLError, OSError, checksum)
        raise AssetError(f"mujoco_menagerie could not fetch '{robot_name}' ({_one_line(exc)}): the first load needs "
                         "a network, or set MENAGERIE_ROOT to a local MuJoCo Menagerie checkout") from None
    if not path.is_file():
        raise AssetError(f"mujoco_menagerie '{robot_name}': '{path}' not found")
    return path, path.parent


def fetch_robot_description(description: str, attribute: str = "", fmt: str = "mjcf") -> tuple[Path, Path]:
    """(model path, repository folder) of a ``robot_descriptions`` module, e.g.
    ``h1_2_mj_description``; importing it clones the description's repository on first use.
    ``attribute`` names the path attribute (default ``MJCF_PATH`` / ``URDF_PATH`` by format)."""
    try:
        importlib.import_module("robot_descriptions")
    except ImportError:
        raise AssetError("asset.source 'robot_descriptions' needs the optional package: pip install "
                         "robot_descriptions (it clones a description on first use, so that needs a network once)") from None
    module_name = f"robot_descriptions.{description}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            raise AssetError(f"robot_descriptions has no description '{description}'") from None
        raise AssetError(f"robot_descriptions '{description}' needs a missing package ({_one_line(exc)})") from None
    except Exception as exc:  # noqa: BLE001 - a failed git clone raises GitCommandError, OSError, ...
        raise AssetError(f"robot_descriptions could not fetch '{description}' ({_one_line(exc)}): the first load "
                         "needs a network") from None
    attribute = attribute or ("URDF_PATH" if fmt == "urdf" else "MJCF_PATH")
    value = getattr(module, attribute, None)
    if not isinstance(value, (str, Path)):
        offered = sorted(a for a in dir(module) if a.endswith("_PATH") or "_PATH_" in a)
        raise AssetError(f"robot_descriptions '{description}' has no {attribute} (it offers: {', '.join(offered)})")
    path = Path(value)
    if not path.is_file():
        raise AssetError(f"robot_descriptions '{description}': {attribute} '{path}' not found")
    base = Path(getattr(module, "REPOSITORY_PATH", path.parent))
    return path, base


def fetch_network_model(source: str, name: str, entry: str = "", fmt: str = "mjcf") -> tuple[Path, Path]:
    """(model path, base folder) from ``mujoco_menagerie`` or ``robot_descriptions``."""
    if source == "mujoco_menagerie":
        return fetch_menagerie_model(name, entry)
    if source == "robot_descriptions":
        return fetch_robot_description(name, entry, fmt)
    raise AssetError(f"unknown network asset source '{source}'")


def _resolve_mesh_path(filename: str, urdf_dir: Path, package_dirs: dict[str, Path]) -> str:
    if filename.startswith("package://"):
        rest = filename[len("package://") :].lstrip("/")
        pkg, _, sub = rest.partition("/")
        if pkg in package_dirs:
            return str(package_dirs[pkg] / sub)
        # ROS convention: the package folder is an ancestor of the URDF.
        for parent in (urdf_dir, *urdf_dir.parents):
            if parent.name == pkg:
                return str(parent / sub)
        raise AssetError(f"cannot resolve '{filename}': add '{pkg}' to asset.package_dirs")
    path = Path(filename)
    return str(path if path.is_absolute() else (urdf_dir / path).resolve())


def urdf_to_xml(urdf_path: Path, package_dirs: dict[str, Path]) -> str:
    """URDF text ready for MuJoCo: absolute mesh paths (COLLADA meshes replaced by STL copies),
    visuals and fixed links kept."""
    root = ET.parse(urdf_path).getroot()
    for mesh in root.iter("mesh"):
        if "filename" in mesh.attrib:
            resolved = _resolve_mesh_path(mesh.attrib["filename"], urdf_path.parent, package_dirs)
            if collada.is_collada(resolved):
                try:
                    resolved = str(collada.stl_copy(Path(resolved)))
                except collada.ColladaError as exc:
                    raise AssetError(f"{urdf_path.name}: {exc}") from None
            mesh.attrib["filename"] = resolved
    # Visual/collision names must be unique for MuJoCo, which otherwise warns on stderr on every
    # load (Fourier GR3 names both feet's cylinders alike) and leaves the geom unnamed.
    seen: set[str] = set()
    for link in root.iter("link"):
        for element in [*link.iter("visual"), *link.iter("collision")]:
            name = element.attrib.get("name")
            if name is None:
                continue
            if name in seen:
                element.attrib["name"] = unique = f"{name}_{link.attrib.get('name', 'link')}"
                name = unique
            seen.add(name)
    for ext in root.findall("mujoco"):
        root.remove(ext)
    # fusestatic=false keeps jointless links (toes, heads, hands) as bodies the map can name.
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(
        ext, "compiler", strippath="false", discardvisual="false", fusestatic="false", balanceinertia="true"
    )
    return ET.tostring(root, encoding="unicode")


def _ensure_free_root(spec: mujoco.MjSpec, root_body: str) -> None:
    """Give ``root_body`` exactly one free joint (replacing slide/hinge root joints, e.g. Atlas)."""
    body = spec.body(root_body)
    if body is None:
        raise AssetError(f"root body '{root_body}' not in model")
    if body.parent.name != spec.worldbody.name:
        raise AssetError(f"root body '{root_body}' is not a child of the world body")
    joints = list(body.joints)
    if len(joints) == 1 and joints[0].type == mujoco.mjtJoint.mjJNT_FREE:
        return
    for joint in joints:
        spec.delete(joint)
    body.add_freejoint(name="root")


def _apply_edits(spec: mujoco.MjSpec, edits: ModelEdits) -> None:
    if edits.min_mass_kg > 0:
        spec.compiler.boundmass = edits.min_mass_kg
    if edits.min_inertia_kg_m2 > 0:
        spec.compiler.boundinertia = edits.min_inertia_kg_m2
    for frame in edits.frames:
        parent = spec.body(frame.parent)
        if parent is None:
            raise AssetError(f"added frame '{frame.name}': parent body '{frame.parent}' not in model")
        if spec.body(frame.name) is not None:
            raise AssetError(f"added frame '{frame.name}': the model already has a body of that name")
        parent.add_body(name=frame.name, pos=list(frame.position_m), quat=list(frame.quat_wxyz))


def load_spec(
    path: Path,
    fmt: str,
    root_body: str,
    package_dirs: dict[str, Path] | None = None,
    add_free_joint: bool = True,
    edits: ModelEdits = ModelEdits(),
) -> mujoco.MjSpec:
    """Parse an MJCF or URDF file into an editable ``MjSpec`` with a free root joint."""
    if fmt not in ("urdf", "mjcf"):
        raise AssetError(f"unknown asset format '{fmt}' (use 'mjcf' or 'urdf')")
    try:
        if fmt == "urdf":
            spec = mujoco.MjSpec.from_string(urdf_to_xml(path, package_dirs or {}))
        else:
            spec = mujoco.MjSpec.from_file(str(path))
    except (ET.ParseError, ValueError, UnicodeDecodeError) as exc:  # MuJoCo raises ValueError on bad XML
        if isinstance(exc, AssetError):
            raise
        detail = " ".join(str(exc).split())
        raise AssetError(f"{path}: not a readable {fmt.upper()} file ({detail})") from None
    _apply_edits(spec, edits)
    if add_free_joint:
        _ensure_free_root(spec, root_body)
    return spec


def compile_model(
    path: Path,
    fmt: str,
    root_body: str,
    package_dirs: dict[str, Path] | None = None,
    add_free_joint: bool = True,
    edits: ModelEdits = ModelEdits(),
) -> mujoco.MjModel:
    """Compile the robot file into a static model."""
    spec = load_spec(path, fmt, root_body, package_dirs, add_free_joint, edits)
    try:
        return spec.compile()
    except ValueError as exc:
        detail = " ".join(str(exc).split())  # one line: MuJoCo errors span several
        raise AssetError(f"{path.name} does not compile: {detail}") from exc


def guess_format(path: Path) -> str:
    return "urdf" if path.suffix.lower() == ".urdf" else "mjcf"
