"""``convert``: human motion files -> MCAP logs (one per clip), continuing past bad files."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from adamorph import __version__
from adamorph.errors import InputError, describe_os_error
from adamorph.motion.clip import HumanClip
from adamorph.motion.features import compute_features
from adamorph.motion.load import LoadOptions, load_motion
from adamorph.motion.skeleton import joint_positions as skeleton_joint_positions
from adamorph.worker_pool import WorkerPool


@dataclass
class ConvertReport:
    converted: list[tuple[Path, Path, int]] = field(default_factory=list)  # (input, output, frames)
    failed: list[tuple[Path, str]] = field(default_factory=list)  # (input, one-line reason)

    @property
    def frames(self) -> int:
        return sum(n for _, _, n in self.converted)


def clip_metadata(clip: HumanClip) -> dict[str, str]:
    return {
        "source_file": clip.source_file,
        "source_format": clip.source_format,
        "source_fps": f"{clip.source_fps:.6g}",
        "fps": f"{clip.fps:.6g}",
        "body_model": clip.body_model,
        "missing_joints": ",".join(clip.missing_joints),
        "stature_m": f"{clip.stature_m:.4f}",
        "tool": f"adamorph {__version__}",
    }


def write_clip_mcap(clip: HumanClip, output: Path, durable: bool = True) -> None:
    from adamorph.io.mcap_human import write_human_mcap  # noqa: PLC0415 - keeps `import adamorph` light

    features = compute_features(clip.root_position, clip.root_rotation, clip.local_rotations, clip.fps)
    # clip.global_joints()'s positions, without the rotations of the leaf joints nobody reads
    joint_positions = skeleton_joint_positions(clip.root_position, clip.root_rotation, clip.local_rotations,
                                               clip.rest_offsets)
    write_human_mcap(output, clip, features, joint_positions, clip_metadata(clip), durable=durable)


def output_path_for(source: Path, output_dir: Path) -> Path:
    return output_dir / f"{source.stem}.mcap"


class _Resolver:
    """``Path.resolve()`` as a string, resolving each folder once: a batch has thousands of files
    in a few folders, and a full resolve (an lstat per path component, then a stat) was ~40 us per
    file for the inputs and as much again for the outputs. Only the last component is looked at
    per file; a link there (or an odd name) takes the full resolve, so the result is the same."""

    def __init__(self) -> None:
        self._folders: dict[str, str] = {}

    def __call__(self, path: Path) -> str:
        parent, name = os.path.split(str(path))
        if name in ("", ".", "..") or os.path.islink(path):
            return str(path.resolve())
        folder = self._folders.get(parent)
        if folder is None:
            folder = self._folders[parent] = str(Path(parent or ".").resolve())
        return os.path.join(folder, name)


_Outcome = tuple[int, Path, Path, int | None, str]  # (input index, input, output, frames or None, error)


def _convert_group(group: list[tuple[int, Path, Path]], options: LoadOptions) -> list[_Outcome]:
    """Convert sources that share one output name, in order: the first that converts takes the
    name, the ones after it are refused (a group is one task, so workers never race for a name)."""
    outcomes: list[_Outcome] = []
    taken_by: Path | None = None
    for index, source, output in group:
        if taken_by is not None:
            outcomes.append((index, source, output, None,
                             f"{source}: output name {output.name} already used by {taken_by}"))
            continue
        try:
            clip = load_motion(source, options)
            write_clip_mcap(clip, output, durable=False)  # one os.sync() for the batch, in convert_files
            outcomes.append((index, source, output, clip.num_frames, ""))
            taken_by = source
        except InputError as exc:
            outcomes.append((index, source, output, None, str(exc)))
        except OSError as exc:
            outcomes.append((index, source, output, None, describe_os_error(exc, output)))
    return outcomes


def _convert_task(args: tuple[list[tuple[int, Path, Path]], LoadOptions]) -> list[_Outcome]:
    return _convert_group(*args)


def _warm_up() -> None:
    """Import the writer and load the compiled BVH number reader before forking, so each worker
    does not repeat it (~0.3 s per process)."""
    from adamorph.io import mcap_human  # noqa: F401, PLC0415
    from adamorph.motion.decimals import read_decimals  # noqa: PLC0415

    read_decimals(b"0", 0, 1)


def convert_files(
    sources: Iterable[Path],
    output_dir: Path,
    options: LoadOptions = LoadOptions(),
    progress: Callable[[Path], None] | None = None,
    single_output: Path | None = None,
    workers: int = 1,
) -> ConvertReport:
    """Convert every source into ``output_dir``; a bad file is recorded and skipped, never fatal.

    ``single_output`` names the file for a one-source call (``-o clip.mcap``). ``workers`` > 1
    converts in that many forked processes (files in the report keep the input order).
    """
    report = ConvertReport()
    sources = list(sources)
    resolve = _Resolver()
    resolved_inputs = {resolve(s) for s in sources}
    groups: dict[Path, list[tuple[int, Path, Path]]] = {}  # output -> its sources, in input order
    outcomes: dict[int, _Outcome] = {}

    def collect(results: list[_Outcome]) -> None:
        for outcome in results:
            outcomes[outcome[0]] = outcome
            if progress is not None:
                progress(outcome[1])

    for index, source in enumerate(sources):
        output = single_output or output_path_for(source, output_dir)
        if resolve(output) in resolved_inputs:
            collect([(index, source, output, None, f"{output}: output would overwrite an input file (choose another -o)")])
        else:
            groups.setdefault(output, []).append((index, source, output))
    tasks = [(group, options) for group in groups.values()]
    if workers > 1 and len(tasks) > 1:
        _warm_up()
        workers = min(workers, len(tasks))
        with WorkerPool(workers) as pool:
            for results in pool.imap(_convert_task, tasks, chunksize=max(1, len(tasks) // (workers * 16))):
                collect(results)
    else:
        for task in tasks:
            collect(_convert_task(task))
    for index in range(len(sources)):
        _, source, output, frames, error = outcomes[index]
        if error:
            report.failed.append((source, error))
        else:
            report.converted.append((source, output, frames))
    if report.converted:
        os.sync()
    return report
