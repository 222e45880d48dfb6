"""Label a motion corpus with the teacher into a dataset folder (layout: ``dataset.format``).

Resumable by construction: a clip file appears only by atomic rename, complete, so after a
crash or ``kill -9`` at any moment the next build keeps every clip whose file carries the
dataset's settings hash and the sha256 of its source as it is now, labels the others, and ends
with the same files an uninterrupted build writes (the teacher is deterministic). A dataset
built with other settings (another registry, robot list, teacher configuration) is refused
with a clear error, never mixed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import h5py

from adamorph.dataset.format import (
    CLIPS_DIR, FORMAT, FORMAT_VERSION, INDEX_FILE, SETTINGS_FILE, DatasetError, DatasetSettings, _differences,
    read_settings,
)
from adamorph.errors import InputError, describe_os_error
from adamorph.io.atomic import atomic_output
from adamorph.motion.load import LoadOptions, find_motion_files
from adamorph.ray_pool import RayPool
from adamorph.worker_pool import WorkerPool

_TEMP_FILE = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp")  # adamorph.io.atomic's temp names


def make_settings(robots: list[str], options: LoadOptions, config) -> DatasetSettings:
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415

    return DatasetSettings(registry_hash=registry_hash(robots), robots=tuple(robots), fps=float(options.fps),
                           load_options=dataclasses.asdict(options), teacher_config=dataclasses.asdict(config))


def _check_or_write_settings(folder: Path, settings: DatasetSettings) -> None:
    if (folder / SETTINGS_FILE).exists():
        stored = read_settings(folder)
        changed = _differences(stored, settings)
        if changed:
            raise DatasetError(f"{folder}: this dataset was built with other {', '.join(changed)}; build into "
                               f"a new folder (or delete this one) rather than mixing labels")
        return
    with atomic_output(folder / SETTINGS_FILE) as stream:
        stream.write(json.dumps(settings.to_json(), indent=2).encode())


SOURCE_SUFFIXES = (".bvh", ".npz", ".mcap")


def find_sources(inputs: Iterable[Path]) -> list[Path]:
    """Files as given, folders searched recursively for BVH, AMASS npz and convert's MCAP
    files (sorted); each file once."""
    return list(dict.fromkeys(find_motion_files(list(inputs), SOURCE_SUFFIXES)))


def clip_ids(sources: list[Path]) -> list[str]:
    """One file-name-safe id per source: the stem where stems are unique, else the path
    relative to the sources' common folder (``a/b/c.bvh`` -> ``a__b__c``)."""
    stems = [s.stem for s in sources]
    if len(set(stems)) == len(stems):
        raw = stems
    else:
        root = Path(os.path.commonpath([s.resolve().parent for s in sources]))
        raw = ["__".join(s.resolve().relative_to(root).with_suffix("").parts) for s in sources]
    ids = [re.sub(r"[^A-Za-z0-9_.\-]", "_", r) for r in raw]
    seen: dict[str, Path] = {}
    for clip_id, source in zip(ids, sources):
        if clip_id in seen:
            raise DatasetError(f"{source}: same clip id {clip_id!r} as {seen[clip_id]} (given twice?)")
        seen[clip_id] = source
    return ids


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _finished_frames(target: Path, settings_hash: str, source_sha256: str) -> int | None:
    """Frames of a finished clip file made from this source with these settings, else None."""
    try:
        with h5py.File(target, "r") as h5:
            if h5.attrs.get("settings_hash") != settings_hash or h5.attrs.get("source_sha256") != source_sha256:
                return None
            return int(h5["human/root_pos"].shape[0])
    except (OSError, KeyError, ValueError):
        return None  # unreadable or foreign: labelled again, atomically replaced


@dataclass
class BuildReport:
    folder: Path
    built: list[tuple[str, Path, int]] = field(default_factory=list)  # (id, source, frames) labelled now
    kept: list[tuple[str, Path, int]] = field(default_factory=list)  # finished by an earlier build
    failed: list[tuple[Path, str]] = field(default_factory=list)  # (source, one-line reason)
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        return sum(f for _, _, f in self.built + self.kept)


@dataclass(frozen=True)
class _Task:
    clip_id: str
    source: Path
    target: Path
    source_sha256: str
    settings: DatasetSettings
    options: LoadOptions
    config: object  # TeacherConfig
    strict: bool = False  # re-raise unexpected errors (the CLI's --debug)


def _label(task: _Task) -> tuple[str, Path, int | None, str]:
    """Label one clip for every robot and write its file; (id, source, frames, error)."""
    from adamorph.io.hdf5 import write_robot_h5  # noqa: PLC0415 - worker-side imports
    from adamorph.motion.load import load_human  # noqa: PLC0415
    from adamorph.metrics import evaluate  # noqa: PLC0415
    from adamorph.robots.registry import get_robot  # noqa: PLC0415
    from adamorph.teacher.solver import TeacherSolver  # noqa: PLC0415
    from adamorph.teacher.targets import build_targets  # noqa: PLC0415

    try:
        clip = load_human(task.source, task.options)
        if clip.num_frames < 3:
            raise InputError(f"{task.source}: {clip.num_frames} frames; a training clip needs at least 3")
        trajectories, metrics = [], {}
        for name in task.settings.robots:
            robot = get_robot(name)
            targets = build_targets(clip, robot)
            trajectory = TeacherSolver(robot, task.config).solve(targets)
            trajectories.append(trajectory)
            metrics[name] = evaluate(clip, robot, trajectory, targets.planted_points(), check_self_collision=False)
        attrs = {"source_file": str(task.source), "source_sha256": task.source_sha256, "producer": "teacher",
                 "settings_hash": task.settings.settings_hash, "registry_hash": task.settings.registry_hash,
                 "clip_id": task.clip_id, "metrics_json": json.dumps(metrics)}
        write_robot_h5(task.target, trajectories, human=clip, attrs=attrs)
        return task.clip_id, task.source, clip.num_frames, ""
    except InputError as exc:
        return task.clip_id, task.source, None, str(exc)
    except OSError as exc:
        return task.clip_id, task.source, None, describe_os_error(exc, task.target)
    except Exception as exc:  # noqa: BLE001 - one clip must not end a corpus run; strict re-raises
        if task.strict:
            raise
        return task.clip_id, task.source, None, (f"{task.source}: internal error ({type(exc).__name__}: {exc}); "
                                                 f"please report it (--debug shows the traceback)")


def metrics_table(clip, results: dict) -> dict[str, dict[str, float]]:
    """Per-robot metrics of teacher results (``teacher.batch.TeacherResult``), with their speed."""
    from adamorph.metrics import evaluate  # noqa: PLC0415
    from adamorph.robots.registry import get_robot  # noqa: PLC0415

    table = {}
    for name, result in results.items():
        row = evaluate(clip, get_robot(name), result.trajectory, result.targets.planted_points())
        row["robot_frames_per_s"] = clip.num_frames / result.seconds if result.seconds > 0 else float("nan")
        table[name] = row
    return table


def output_attributes(source: Path, table: dict[str, dict[str, float]], producer: str = "teacher") -> dict[str, str]:
    """Root attributes of a labelled output file (HDF5 / MCAP metadata)."""
    from adamorph.robots.registry import registry_hash  # noqa: PLC0415

    return {"source_file": str(source), "producer": producer, "registry_hash": registry_hash(table),
            "metrics_json": json.dumps(table)}


def _remove_stale_temp_files(*folders: Path) -> None:
    """Temp files of a build that was killed mid-write (a clean exit removes its own)."""
    for folder in folders:
        for path in folder.iterdir():
            if _TEMP_FILE.match(path.name) and path.is_file():
                path.unlink(missing_ok=True)


def build_dataset(sources: Iterable[Path], folder: Path, robots: list[str], options: LoadOptions = LoadOptions(),
                  config=None, workers: int | None = None,
                  progress: Callable[[str, int, int], None] | None = None, strict: bool = False,
                  ray_address: str | None = None) -> BuildReport:
    """Label every source (BVH, AMASS npz, convert's MCAP) for every robot into ``folder``.

    Clips finished by an earlier build with the same settings are kept; bad sources are recorded
    in the report (and index.json) and skipped. ``workers`` processes (default: one per core)
    take one clip each; with ``ray_address`` (``""``: a local Ray, or a cluster address) the
    clips are Ray tasks instead (``workers``: at most that many at once), with the same files.
    ``progress(clip_id, done, total)`` is called after every clip. An unexpected error in one
    clip is recorded as that clip's failure unless ``strict``.
    """
    from adamorph.robots.registry import get_robot  # noqa: PLC0415
    from adamorph.teacher.solver import TeacherConfig, warm_up  # noqa: PLC0415

    start = time.perf_counter()
    config = config or TeacherConfig()
    sources = list(sources)
    folder = Path(folder)
    settings = make_settings(robots, options, config)
    if folder.is_dir() and not (folder / SETTINGS_FILE).exists() and \
            any(not _TEMP_FILE.match(p.name) and p.name != CLIPS_DIR for p in folder.iterdir()):
        raise DatasetError(f"{folder}: folder holds other files and no {SETTINGS_FILE}; build into a new or "
                           f"empty folder")
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    clips = folder / CLIPS_DIR
    clips.mkdir(exist_ok=True)
    _remove_stale_temp_files(folder, clips)  # (before the settings: one may be a half dataset.json)
    _check_or_write_settings(folder, settings)
    report = BuildReport(folder=folder)
    tasks: list[_Task] = []
    for clip_id, source in zip(clip_ids(sources), sources):
        try:
            digest = file_sha256(source)
        except OSError as exc:
            report.failed.append((source, describe_os_error(exc, source)))
            continue
        target = clips / f"{clip_id}.h5"
        frames = _finished_frames(target, settings.settings_hash, digest) if target.exists() else None
        if frames is not None:
            report.kept.append((clip_id, source, frames))
        else:
            tasks.append(_Task(clip_id, source, target, digest, settings, options, config, strict))
    total, done = len(tasks), 0
    if tasks:
        for name in robots:  # compiled once here: inherited by forked workers, on-disk caches for Ray's
            get_robot(name)
        warm_up(get_robot(robots[0]))
    pool_workers = max(1, min(workers or os.cpu_count() or 1, len(tasks)))

    def record(result: tuple[str, Path, int | None, str]) -> None:
        nonlocal done
        clip_id, source, frames, error = result
        if error:
            report.failed.append((source, error))
        else:
            report.built.append((clip_id, source, frames))
        done += 1
        if progress is not None:
            progress(clip_id, done, total)

    if tasks and (ray_address is not None or pool_workers > 1):
        with RayPool(ray_address, workers) if ray_address is not None else WorkerPool(pool_workers) as pool:
            for result in pool.imap_unordered(_label, tasks):
                record(result)
    else:
        for task in tasks:
            record(_label(task))
    report.seconds = time.perf_counter() - start
    if created and not (report.built or report.kept):  # every source failed: leave nothing behind
        (folder / SETTINGS_FILE).unlink(missing_ok=True)
        clips.rmdir()
        folder.rmdir()
        return report
    _write_index(folder, report, sources)
    return report


def _write_index(folder: Path, report: BuildReport, sources: list[Path]) -> None:
    order = {s: k for k, s in enumerate(sources)}  # source order, whatever order workers finished in
    finished = sorted(report.built + report.kept, key=lambda item: order[item[1]])
    index = {"format": FORMAT, "format_version": FORMAT_VERSION,
             "clips": [{"id": i, "source": str(s), "frames": f, "file": f"{CLIPS_DIR}/{i}.h5"} for i, s, f in finished],
             "failed": [{"source": str(s), "error": e} for s, e in sorted(report.failed, key=lambda x: order.get(x[0], 0))],
             "frames": report.frames}
    with atomic_output(folder / INDEX_FILE) as stream:
        stream.write(json.dumps(index, indent=2).encode())


