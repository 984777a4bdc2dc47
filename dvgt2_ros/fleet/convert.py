# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Dataset conversions on Ray: one scene or log per task, with run_fleet's manifest and resume.

:func:`convert_fleet` runs a :class:`Conversion` -- the converter's own one-item function
(:func:`dvgt2_ros.bag.nuscenes.convert_scene`, :func:`dvgt2_ros.bag.openscene.convert_log`), so
every bag is byte for byte what the sequential converter writes -- on the workers of an
:class:`~dvgt2_ros.fleet.engine.Engine`. A worker keeps what its first item loaded (the nuScenes
tables: hundreds of MB for trainval, read once per worker, not once per scene). Atomicity is the
converters' own (BagWriter stages every bag and renames it when complete); what a dead worker
staged is removed. ``OUT/manifest.json`` (:mod:`dvgt2_ros.fleet.manifest`) records every bag
after it finishes; a rerun skips the bags that are complete for the same options and converts
the others; a bad scene is reported with its error while the others finish.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
from pathlib import Path
import shutil
import sys
import time
from typing import Any, Callable, Optional, Sequence

from dvgt2_ros.bag import nuscenes, openscene
from dvgt2_ros.bag.nuscenes_tables import NuScenesTables
from dvgt2_ros.bag.writer import BagWriter
from dvgt2_ros.cli import EXIT_FAILURE, run_main
from dvgt2_ros.fleet.engine import add_engine_arguments, Engine, EngineOptions
from dvgt2_ros.fleet.engine import options_from_args
from dvgt2_ros.fleet.errors import FleetError
from dvgt2_ros.fleet.manifest import COMPLETE, decide, fingerprint, key_of, Manifest, MISSING
from dvgt2_ros.fleet.manifest import skipped_entry, summarise
from dvgt2_ros.fleet.pool import Item, Outcome, run_items
from dvgt2_ros.json_io import plain
from dvgt2_ros.runtime.provenance import code_revision
from tqdm import tqdm


@dataclasses.dataclass(frozen=True)
class Conversion:
    """A dataset converter as the fleet runs it.

    Args:
        prog: the command ('nuscenes_to_bag'), the manifest's producer.
        unit: what an item is ('scene', 'log').
        names: the items to convert, in order (their bags are OUT/<name>).
        job: ``job(context, name) -> report``, converting one item (picklable).
        setup: ``setup() -> context``, run once per worker (None: no context).
        options: everything that shapes the bags (the resume key and the manifest's settings).
        frames: the frames of an item's report.
        describe: the lines printed for an item's report.
        overwrite: reconvert items whose existing bag is not complete for these options. The
            jobs themselves always overwrite: every item submitted may be written (its bag was
            missing, or stale with ``overwrite``), and a retry must replace what a killed
            attempt had completed.
    """

    prog: str
    unit: str
    names: Sequence[str]
    job: Callable[[Any, str], Any]
    setup: Optional[Callable[[], Any]]
    options: dict
    frames: Callable[[Any], int]
    describe: Callable[[Any], list]
    overwrite: bool = False


# -- the two converters ---------------------------------------------------------------------------

def _nuscenes_scene(tables: NuScenesTables, name: str, **kwargs):
    """Convert one scene with a worker's tables (the job of a nuScenes conversion)."""
    return nuscenes.convert_scene(tables, name, **kwargs)


def _openscene_log(_, name: str, *, data_root, split: str, **kwargs):
    """Convert one log (the job of an OpenScene conversion; no context)."""
    return openscene.convert_log(data_root, split, name, **kwargs)


def _key_frames(report) -> int:
    return report.key_frames


def _frames(report) -> int:
    return report.frames


def nuscenes_conversion(dataroot, version: str, out, *, scenes=None, storage: str = 'mcap',
                        compress: str = 'none', sweeps: bool = False, lidar: bool = False,
                        overwrite: bool = False,
                        describe: Callable[[Any], list] = lambda report: []) -> Conversion:
    """Return the conversion of nuScenes scenes (arguments as :func:`nuscenes.convert`).

    Raises:
        BagError: the scene table cannot be read or a scene is unknown.
    """
    names = nuscenes.scene_names(dataroot, version, scenes)
    options = {'dataset': 'nuscenes', 'dataroot': str(Path(dataroot).resolve()),
               'version': version, 'sweeps': sweeps, 'lidar': lidar, 'storage': storage,
               'compress': compress}
    job = functools.partial(_nuscenes_scene, out=Path(out), storage=storage, compress=compress,
                            sweeps=sweeps, lidar=lidar, overwrite=True)
    return Conversion('nuscenes_to_bag', 'scene', names, job,
                      functools.partial(NuScenesTables, Path(dataroot), version), options,
                      _key_frames, describe, overwrite)


def openscene_conversion(data_root, split: str, out, *, logs=None, storage: str = 'mcap',
                         compress: str = 'none', overwrite: bool = False,
                         describe: Callable[[Any], list] = lambda report: []) -> Conversion:
    """Return the conversion of OpenScene logs (arguments as :func:`openscene.convert`).

    Raises:
        BagError: the split folder is missing or empty.
    """
    names = list(logs) if logs else openscene.list_logs(data_root, split)
    options = {'dataset': 'openscene', 'data_root': str(Path(data_root).resolve()),
               'split': split, 'storage': storage, 'compress': compress}
    job = functools.partial(_openscene_log, data_root=Path(data_root), split=split,
                            out=Path(out), storage=storage, compress=compress,
                            overwrite=True)
    return Conversion('openscene_to_bag', 'log', names, job, None, options, _frames, describe,
                      overwrite)


# -- the run --------------------------------------------------------------------------------------

def convert_fleet(conversion: Conversion, out, *, retries: int = 2,
                  engine_options: EngineOptions = EngineOptions(), progress: bool = True,
                  log: Callable[[str], None] = tqdm.write) -> dict[str, Any]:
    """Convert every item of `conversion` into OUT/<name> on Ray; return the summary.

    Args:
        conversion: what to convert (:func:`nuscenes_conversion`, :func:`openscene_conversion`).
        out: the folder of the bags and of manifest.json (the conversion's ``out``).
        retries: further attempts of an item whose worker died.
        engine_options: where to run.
        progress: a progress bar over the items.
        log: prints one line.

    Returns:
        done / failed / skipped counts, frames, failed_bags, seconds, the manifest path.

    Raises:
        FleetError: existing bags that would be replaced without its `overwrite`, a manifest of
            another command, an engine that cannot start.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FleetError(f'--out {str(out)!r} exists and is not a folder')
    key = key_of(conversion.options)
    manifest = Manifest.load(out, conversion.prog)
    todo, skip, stale = [], [], []
    for name in conversion.names:
        entry = manifest.entry(name)
        state = decide(entry, key, None, {'bag': fingerprint(out / name)})
        if state == COMPLETE:
            skip.append(entry)
        else:
            todo.append(name)
            if state != MISSING:
                stale.append(name)
    if stale and not conversion.overwrite:
        shown = ', '.join(repr(str(out / n)) for n in stale[:5])
        raise FleetError(f'{shown}{" ..." if len(stale) > 5 else ""} exist(s) but are not '
                         'complete conversions with these options (per manifest.json); pass '
                         '--overwrite to reconvert them')
    manifest.update(key=key, settings=conversion.options,
                    provenance={'producer': conversion.prog, **code_revision()})
    for entry in skip:
        manifest.record(skipped_entry(entry))
    start = time.perf_counter()
    if todo:
        try:
            _convert(conversion, todo, out, retries, engine_options, progress, manifest, key,
                     log)
        finally:
            manifest.order(conversion.names)
    entries = [manifest.entry(n) for n in conversion.names]
    summary = summarise(e for e in entries if e is not None)
    summary.update(seconds=time.perf_counter() - start, manifest=str(manifest.path),
                   items=len(conversion.names))
    log(f'{conversion.prog}: {summary["items"]} {conversion.unit}(s): {summary["done"]} '
        f'converted, {summary["failed"]} failed, {summary["skipped"]} skipped (complete '
        f'already) in {summary["seconds"]:.1f} s; manifest: {summary["manifest"]}')
    return summary


def _convert(conversion: Conversion, todo: list, out: Path, retries: int,
             engine_options: EngineOptions, progress: bool, manifest: Manifest, key: str,
             log: Callable[[str], None]) -> None:
    bar = tqdm(total=len(todo), desc=f'{conversion.unit}s', unit=conversion.unit,
               disable=not progress)
    finished: set[str] = set()

    def on_result(outcome: Outcome) -> None:
        entry = {'bag': outcome.name, 'status': outcome.status, 'frames': 0,
                 'attempts': outcome.attempts, 'seconds': round(outcome.seconds, 3),
                 'worker': outcome.worker, 'error': outcome.error, 'key': key,
                 'input_fingerprint': None}
        if outcome.status == 'done':
            report = outcome.value
            entry.update(frames=conversion.frames(report),
                         messages=sum(report.messages.values()),
                         report=plain(dataclasses.asdict(report)),
                         outputs={'bag': fingerprint(out / outcome.name)})
            for line in conversion.describe(report):
                log(line)
        else:
            log(f'{conversion.prog}: {outcome.name}: FAILED after {outcome.attempts} '
                f'attempt(s): {outcome.error}')
            if outcome.details:
                log(outcome.details)
        finished.add(outcome.name)
        manifest.record(entry)
        bar.update()

    def on_retry(name: str, attempt: int, error: str) -> None:
        log(f'{conversion.prog}: {name}: attempt {attempt} failed ({error}); retrying')

    try:
        with Engine(engine_options) as engine:
            manifest.update(ray=engine.describe())
            run_items([Item(name, name) for name in todo], conversion.job,
                      setup=conversion.setup,
                      workers=engine.workers, cpus=engine.cpus_per_worker,
                      gpus=engine.gpus_per_worker, retries=retries, on_result=on_result,
                      on_retry=on_retry)
    finally:
        bar.close()
        for name in todo:     # every worker is gone: what an unfinished attempt staged can go
            if name not in finished or manifest.entry(name)['status'] != 'done':
                shutil.rmtree(BagWriter(out / name).staging, ignore_errors=True)


def add_fleet_arguments(parser: argparse.ArgumentParser, unit: str) -> None:
    """Add --workers / --address (and the engine's options) and --retries to a converter CLI."""
    add_engine_arguments(parser, f'{unit}s')
    parser.add_argument('--retries', type=int, default=2,
                        help=f'with --workers / --address: further attempts of a {unit} whose '
                             'worker died (default: %(default)s)')


def run_converter(prog: str, args: argparse.Namespace, unit: str,
                  describe: Callable[[Any], list[str]],
                  convert_here: Callable[[Callable[[Any], None]], list],
                  conversion: Callable[[], Conversion]) -> int:
    """Run a converter command: in this process, or as Ray tasks with --workers / --address.

    Args:
        prog: the executable, for messages.
        args: its parsed arguments (out, no_progress, workers, address, retries, ...).
        unit: 'scene' or 'log', for messages.
        describe: the lines printed for one converted item's report.
        convert_here: converts every item in process, calling its argument with each report.
        conversion: builds the Conversion the fleet runs.

    Returns:
        The exit code: 0, or 1 when an item failed on the fleet (named); bad input in
        process is a Dvgt2Error (exit 2) from run_main.
    """
    def report(rep) -> None:
        print('\n'.join(describe(rep)))
        sys.stdout.flush()

    def body() -> int:
        engine_options = options_from_args(args)
        if args.workers is None and args.address is None:
            reports = convert_here(report)
            print(f'converted {len(reports)} {unit}(s) into {args.out}')
            return 0
        summary = convert_fleet(conversion(), args.out, retries=args.retries,
                                engine_options=engine_options, progress=not args.no_progress)
        if summary['failed_bags']:
            print(f'{prog}: {len(summary["failed_bags"])} {unit}(s) failed: '
                  f'{", ".join(map(repr, summary["failed_bags"]))}', file=sys.stderr)
            return EXIT_FAILURE
        return 0

    return run_main(prog, body)
