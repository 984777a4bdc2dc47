# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""run_fleet: run_bag over many bags on Ray workers, on this machine or a cluster; resumable.

    run_fleet BAG_OR_FOLDER [...] --params-file FILE [-p NAME:=VALUE] --out DIR [--npz]
              [--npz-points] [--workers N] [--address ADDR] [--cpus-per-worker C]
              [--gpus-per-worker G] [--retries R] [--no-progress]

Every bag runs exactly the offline runner's code (:func:`dvgt2_ros.ros.runner.run`) in a Ray
worker and writes ``DIR/<bag name>/`` -- byte for byte the results bag that
``run_bag BAG --out DIR/<bag name>`` writes, provenance included (its producer is ``run_bag``,
the code path that made it; the fleet is recorded in the manifest) -- and with ``--npz``
``DIR/<bag name>.npz``. One Ray actor per worker loads the model once and keeps it for every bag
it runs (``--task-per-bag``: one task per bag, each loading the checkpoint; the fleet benchmark
measures both). Bags are handed out largest first, to whichever worker is free.
``DIR/manifest.json`` (:mod:`dvgt2_ros.fleet.manifest`) is rewritten after every bag; a rerun
into the same DIR skips every complete bag of the same settings and computes only the others.
A worker that dies (OOM, SIGKILL, a lost node) costs an attempt: its bag is retried up to
``--retries`` times, and its partial output never appears (the runner stages the bag and the
.npz and renames them when complete; what a dead worker staged is removed). A bag that fails
for its own reasons (a corrupt bag) is reported with its error while the others
finish; the exit code is then 1, naming the failed bags.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import functools
import json
from pathlib import Path
import shutil
import sys
import time
from typing import Any, Callable, Optional

from dvgt2_ros.bag.writer import add_output_arguments, BagWriter
from dvgt2_ros.cli import EXIT_FAILURE, run_main, UsageError
from dvgt2_ros.evaluation.evaluate import find_bags
from dvgt2_ros.evaluation.results import load_provenance
from dvgt2_ros.fleet.engine import add_engine_arguments, Engine, EngineOptions
from dvgt2_ros.fleet.engine import options_from_args
from dvgt2_ros.fleet.errors import FleetError
from dvgt2_ros.fleet.manifest import COMPLETE, decide, fingerprint, key_of, Manifest, MISSING
from dvgt2_ros.fleet.manifest import skipped_entry, summarise
from dvgt2_ros.fleet.pool import Item, Outcome, run_items
from dvgt2_ros.json_io import plain
from dvgt2_ros.ros.runner import run
from dvgt2_ros.runtime.provenance import checkpoint_fingerprint, KEY as PROVENANCE_KEY
from dvgt2_ros.runtime.session import Session
from dvgt2_ros.runtime.settings import load_settings, Settings
import numpy as np
import torch
from tqdm import tqdm
import yaml

PROG = 'run_fleet'
#: The producer named in each results bag's provenance: the code path that wrote it.
RESULTS_PRODUCER = 'run_bag'
DEFAULT_RETRIES = 2


@dataclasses.dataclass(frozen=True)
class FleetOptions:
    """What run_fleet writes and how it schedules.

    Args:
        out: the output folder DIR.
        npz: also write DIR/<bag>.npz.
        npz_points: keep point maps and confidences in the .npz.
        storage: results bag storage ('mcap', 'sqlite3').
        compress: 'none' or 'zstd'.
        overwrite: recompute bags whose earlier outputs do not match (else refuse).
        max_frames: stop each bag after this many frames (0: all).
        retries: further attempts of a bag whose worker died.
        task_per_bag: one Ray task per bag (loads the model per bag) instead of actors.
        progress: progress bars.
    """

    out: Path
    npz: bool = False
    npz_points: bool = False
    storage: str = 'mcap'
    compress: str = 'none'
    overwrite: bool = False
    max_frames: int = 0
    retries: int = DEFAULT_RETRIES
    task_per_bag: bool = False
    progress: bool = True

    def outputs(self) -> dict[str, Any]:
        """Return the options that shape the output files (part of the resume key)."""
        return {'storage': self.storage, 'compress': self.compress, 'npz': self.npz,
                'npz_points': self.npz_points, 'max_frames': self.max_frames}


@dataclasses.dataclass(frozen=True)
class BagJob:
    """One bag's run, as a worker gets it."""

    bag: Path
    out: Path
    npz: Optional[Path]
    settings: Settings
    storage: str
    compress: str
    overwrite: bool
    keep_points: bool
    max_frames: int


# -- what the workers run -------------------------------------------------------------------------

def load_worker_model(settings: Settings, threads: int):
    """Load the model of `settings` the way run_bag does (a worker's context, built once).

    Args:
        settings: the run's settings.
        threads: torch CPU threads of this worker (its CPU share).

    Returns:
        The loaded DVGT2 model.
    """
    torch.set_num_threads(max(1, threads))
    session = Session(settings)
    try:
        return session.model
    finally:
        session.close()


def run_bag_job(model, job: BagJob) -> dict:
    """Run one bag with an already loaded model; return run()'s counts (with the provenance)."""
    return run(job.bag, job.settings, job.out, job.npz, storage=job.storage,
               compress=job.compress, overwrite=job.overwrite, keep_points=job.keep_points,
               max_frames=job.max_frames, progress=False, model=model,
               producer=RESULTS_PRODUCER)


# -- outputs --------------------------------------------------------------------------------------

def bag_name(bag: Path) -> str:
    """Return the name of a bag's outputs: its folder name, or a bag file's stem."""
    return bag.stem if bag.is_file() else bag.name


def output_paths(out: Path, name: str, npz: bool) -> dict[str, Path]:
    """Return the outputs of one bag: {'bag': DIR/<name>, 'npz': DIR/<name>.npz (with npz)}."""
    paths = {'bag': out / name}
    if npz:
        paths['npz'] = out / f'{name}.npz'
    return paths


def remove_partial(out: Path, name: str) -> list[Path]:
    """Remove what an unfinished attempt of one bag may have left; return what was removed.

    Those are the runner's staging places: the results bag's hidden staging folder
    (:attr:`BagWriter.staging`), the swap folder of an overwrite, and the staged .npz.
    """
    bag = out / name
    candidates = [BagWriter(bag).staging, out / f'.{name}.old',
                  out / f'.{name}.npz.partial.npz']
    removed = []
    for path in candidates:
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        elif path.exists():
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed


def weights_record(settings: Settings) -> dict[str, Any]:
    """Return what identifies the weights (part of the resume key).

    Raises:
        RuntimeInputError: the checkpoint cannot be read.
    """
    if not settings.checkpoint:
        return {'untrained': True, 'seed': settings.seed}
    return {'untrained': False, 'checkpoint': checkpoint_fingerprint(settings.checkpoint)}


def _provenance_matches(record: Optional[dict], settings_plain: dict, weights: dict) -> bool:
    """Whether a results provenance record was made with these settings and weights."""
    if not isinstance(record, dict) or record.get('settings') != settings_plain:
        return False
    if weights['untrained']:
        return record.get('untrained') is True
    return record.get('untrained') is False and record.get('checkpoint') == weights['checkpoint']


def _bag_provenance(bag: Path) -> Optional[dict]:
    """Return the provenance in a results bag's metadata.yaml (None: unreadable or absent)."""
    try:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text(encoding='utf-8'))
        record = json.loads(meta['rosbag2_bagfile_information']['custom_data'][PROVENANCE_KEY])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None
    return record if isinstance(record, dict) else None


def results_match(paths: dict[str, Path], settings_plain: dict, weights: dict,
                  npz_points: bool) -> bool:
    """Check the content of one bag's outputs: their provenance says these settings.

    The results bag's metadata.yaml custom_data and the .npz carry the provenance the runner
    wrote; with ``npz_points`` the .npz must also hold the point maps.
    """
    if not _provenance_matches(_bag_provenance(paths['bag']), settings_plain, weights):
        return False
    if 'npz' in paths:
        try:
            if not _provenance_matches(load_provenance(paths['npz']), settings_plain, weights):
                return False
            if npz_points:
                with np.load(paths['npz'], allow_pickle=False) as npz:
                    return 'points' in npz.files
        except Exception:  # noqa: B902 - an unreadable npz is simply not complete
            return False
    return True


# -- the run --------------------------------------------------------------------------------------

@dataclasses.dataclass
class _Plan:
    """What a run does with each bag."""

    run: list = dataclasses.field(default_factory=list)        # (name, bag, input fingerprint)
    skip: list = dataclasses.field(default_factory=list)       # earlier entries
    stale: list = dataclasses.field(default_factory=list)      # names


def _plan(bags: list[Path], names: list[str], manifest: Manifest, key: str,
          options: FleetOptions, settings_plain: dict, weights: dict) -> _Plan:
    plan = _Plan()
    for bag, name in zip(bags, names):
        paths = output_paths(options.out, name, options.npz)
        source = fingerprint(bag)
        entry = manifest.entry(name)
        state = decide(entry, key, source, {k: fingerprint(p) for k, p in paths.items()},
                       functools.partial(results_match, paths, settings_plain, weights,
                                         options.npz_points))
        if state == COMPLETE:
            plan.skip.append(entry)
            continue
        if state != MISSING and not _ours(paths, settings_plain, weights):
            plan.stale.append(name)
        plan.run.append((name, bag, source))
    return plan


def _ours(paths: dict[str, Path], settings_plain: dict, weights: dict) -> bool:
    """Whether every existing output of a bag was made with these settings and weights.

    Such outputs come from an unfinished attempt of this very computation (e.g. a worker killed
    between writing the bag and the .npz) and may be recomputed without --overwrite.
    """
    records = []
    if paths['bag'].exists():
        records.append(_bag_provenance(paths['bag']))
    if 'npz' in paths and paths['npz'].exists():
        try:
            records.append(load_provenance(paths['npz']))
        except Exception:  # noqa: B902 - unreadable: not known to be ours
            return False
    return all(_provenance_matches(r, settings_plain, weights) for r in records)


def run_fleet(bags: list[Path], settings: Settings, options: FleetOptions,
              engine_options: EngineOptions = EngineOptions(),
              log: Callable[[str], None] = tqdm.write) -> dict[str, Any]:
    """Run every bag (see the module docstring); return the summary.

    Args:
        bags: input bags (folders or files), names unique.
        settings: the node settings.
        options: outputs and scheduling.
        engine_options: where to run.
        log: prints one line (per bag, retries, the summary).

    Returns:
        done / failed / skipped counts, frames, seconds, frames_per_s, per-worker figures,
        failed_bags, the manifest path and the engine description.

    Raises:
        FleetError: repeated bag names, outputs that would be replaced without ``overwrite``,
            a foreign manifest, or an engine that cannot start.
    """
    out = Path(options.out)
    if out.exists() and not out.is_dir():
        raise FleetError(f'--out {str(out)!r} exists and is not a folder')
    bags = [Path(b) for b in bags]
    names = [bag_name(b) for b in bags]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise FleetError(f'bags must have unique names (their outputs are DIR/<name>); '
                         f'repeated: {repeated!r}')
    hidden = [n for n in names if n.startswith('.') or n == 'manifest']
    if hidden:
        raise FleetError(f'bag names {hidden!r} cannot name outputs (hidden or reserved)')
    settings_plain = plain(dataclasses.asdict(settings))
    weights = weights_record(settings)
    key = key_of({'settings': settings_plain, 'weights': weights, 'outputs': options.outputs()})
    manifest = Manifest.load(out, PROG)
    plan = _plan(bags, names, manifest, key, options, settings_plain, weights)
    if plan.stale and not options.overwrite:
        shown = ', '.join(repr(str(out / n)) for n in plan.stale[:5])
        more = f' and {len(plan.stale) - 5} more' if len(plan.stale) > 5 else ''
        raise FleetError(f'{shown}{more}: results of other settings (or of unknown origin) '
                         'exist; pass --overwrite to recompute them')
    manifest.update(key=key, settings=settings_plain, options=options.outputs(),
                    weights=weights)
    for entry in plan.skip:
        manifest.record(skipped_entry(entry))
    start = time.perf_counter()
    outcomes: list[Outcome] = []
    engine_info: dict[str, Any] = {}
    if plan.run:
        try:
            outcomes, engine_info = _compute(plan, settings, options, engine_options, manifest,
                                             key, log)
        finally:
            manifest.order(names)
    seconds = time.perf_counter() - start
    entries = [manifest.entry(n) for n in names]
    summary = summarise(e for e in entries if e is not None)
    summary.update(seconds=seconds, frames_per_s=summary['frames'] / seconds if seconds else 0.0,
                   workers=_per_worker(entries, {o.name for o in outcomes}),
                   manifest=str(manifest.path), ray=engine_info, bags=len(names))
    _log_summary(summary, log)
    return summary


def _compute(plan: _Plan, settings: Settings, options: FleetOptions,
             engine_options: EngineOptions, manifest: Manifest, key: str,
             log: Callable[[str], None]) -> tuple[list[Outcome], dict]:
    """Start the engine and run the bags of the plan, recording each as it finishes."""
    out = Path(options.out)
    todo = {name: (bag, source) for name, bag, source in plan.run}
    finished: set[str] = set()
    progress = options.progress
    bags_bar = tqdm(total=len(todo), desc='bags', unit='bag', disable=not progress, position=0)
    frames_bar = tqdm(desc='frames', unit='frame', disable=not progress, position=1)

    def on_result(outcome: Outcome) -> None:
        bag, source = todo[outcome.name]
        entry = {'bag': outcome.name, 'status': outcome.status, 'frames': 0,
                 'attempts': outcome.attempts, 'seconds': round(outcome.seconds, 3),
                 'worker': outcome.worker, 'error': outcome.error, 'input': str(bag.resolve()),
                 'key': key, 'input_fingerprint': source}
        if outcome.status == 'done':
            counts = outcome.value
            paths = output_paths(out, outcome.name, options.npz)
            entry.update(frames=counts['frames'], messages=counts['messages'],
                         rejected=counts['rejected'], resets=counts['resets'],
                         load_seconds=round(outcome.setup_seconds, 3),
                         outputs={k: fingerprint(p) for k, p in paths.items()})
            if not manifest.data.get('provenance'):
                manifest.data['provenance'] = counts['provenance']
            frames_bar.update(counts['frames'])
            log(f'{PROG}: {outcome.name}: {counts["frames"]} frames in {outcome.seconds:.1f} s '
                f'on {outcome.worker}' + (f' (attempt {outcome.attempts})'
                                          if outcome.attempts > 1 else ''))
        else:
            log(f'{PROG}: {outcome.name}: FAILED after {outcome.attempts} attempt(s): '
                f'{outcome.error}')
            if outcome.details:
                log(outcome.details)
        finished.add(outcome.name)
        manifest.record(entry)
        bags_bar.update()

    def on_retry(name: str, attempt: int, error: str) -> None:
        remove_partial(out, name)
        log(f'{PROG}: {name}: attempt {attempt} failed ({error}); retrying')

    try:
        with Engine(engine_options) as engine:
            info = engine.describe()
            manifest.update(ray=info)
            threads = int(engine.cpus_per_worker)
            # overwrite=True: every bag submitted may be written (its outputs were missing, or
            # stale with --overwrite: decided above), and a retry must be able to replace what
            # a killed attempt had already completed (killed after the rename)
            items = [Item(name, BagJob(bag=bag, out=out / name,
                                       npz=output_paths(out, name, True)['npz']
                                       if options.npz else None,
                                       settings=settings, storage=options.storage,
                                       compress=options.compress, overwrite=True,
                                       keep_points=options.npz_points,
                                       max_frames=options.max_frames))
                     for name, (bag, _) in sorted(todo.items(), key=_largest_first)]
            outcomes = run_items(items, run_bag_job,
                                 setup=functools.partial(load_worker_model, settings, threads),
                                 workers=engine.workers, cpus=engine.cpus_per_worker,
                                 gpus=engine.gpus_per_worker, retries=options.retries,
                                 actors=not options.task_per_bag, on_result=on_result,
                                 on_retry=on_retry)
    finally:
        bags_bar.close()
        frames_bar.close()
        # every worker is gone now: what an unfinished attempt staged can go
        for name in todo:
            if name not in finished or manifest.entry(name)['status'] != 'done':
                remove_partial(out, name)
    return outcomes, info


def _largest_first(item) -> int:
    """Sort key: the largest input bags first, so that the last bag to finish is a short one."""
    _, (_, source) = item
    if not source:
        return 0
    return -(source.get('bytes') or sum(source.get('files', {}).values()))


def _per_worker(entries, computed: set[str]) -> dict[str, dict[str, float]]:
    """Return frames, bags, busy seconds and frames/s per worker of this run's done bags."""
    table: dict[str, dict[str, float]] = collections.defaultdict(
        lambda: {'bags': 0, 'frames': 0, 'seconds': 0.0})
    for entry in entries:
        if entry is None or entry['bag'] not in computed or entry['status'] != 'done':
            continue
        row = table[entry['worker']]
        row['bags'] += 1
        row['frames'] += entry['frames']
        row['seconds'] += entry['seconds']
    for row in table.values():
        row['frames_per_s'] = row['frames'] / row['seconds'] if row['seconds'] else 0.0
    return dict(table)


def _log_summary(summary: dict, log: Callable[[str], None]) -> None:
    ray_info = summary['ray']
    where = (f' on {ray_info["workers"]} worker(s), {ray_info["mode"]} Ray '
             f'({", ".join(ray_info["nodes"])})' if ray_info else '')
    log(f'{PROG}: {summary["bags"]} bag(s): {summary["done"]} done, {summary["failed"]} failed, '
        f'{summary["skipped"]} skipped; {summary["frames"]} frames in '
        f'{summary["seconds"]:.1f} s ({summary["frames_per_s"]:.2f} frames/s){where}')
    for worker, row in sorted(summary['workers'].items()):
        log(f'{PROG}:   {worker}: {row["bags"]} bag(s), {row["frames"]} frames, '
            f'{row["frames_per_s"]:.2f} frames/s while busy')
    log(f'{PROG}: manifest: {summary["manifest"]}')


# -- command line ---------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``run_fleet``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Run run_bag over many bags on Ray workers, on this machine (Ray started '
                    'here on 127.0.0.1 and stopped at the end) or on a cluster (--address). '
                    'Each bag writes DIR/<bag name>/, exactly what run_bag BAG --out '
                    'DIR/<bag name> writes, and with --npz DIR/<bag name>.npz; '
                    'DIR/manifest.json records every bag; a rerun skips complete bags; the bag '
                    'of a killed worker is retried; exit 1 names the bags that failed.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog='Examples: run_fleet bags/ --params-file config/nuscenes.yaml '
               '-p checkpoint:=dvgt2.pt --out results --npz --workers 2 | on a cluster: '
               'ray start --head --num-gpus 8 (on the head), then run_fleet ... '
               '--address HEAD:6379 --gpus-per-worker 1')
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG_OR_FOLDER',
                        help='bag folder / file, or a folder of bags (its sub-folders with a '
                             'metadata.yaml)')
    parser.add_argument('--params-file', type=Path, required=True,
                        help="the node's ROS parameter file (e.g. config/nuscenes.yaml)")
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='override one parameter, as with --ros-args -p (repeatable)')
    parser.add_argument('--out', type=Path, required=True,
                        help='output folder: <bag name>/ results bags, manifest.json')
    parser.add_argument('--npz', action='store_true',
                        help='also write per-frame results <bag name>.npz')
    parser.add_argument('--npz-points', action='store_true',
                        help='keep pointmaps and confidences in the .npz (needs --npz; what '
                             'evaluate --results needs)')
    parser.add_argument('--max-frames', type=int, default=0,
                        help='stop each bag after this many model frames (0: all)')
    parser.add_argument('--retries', type=int, default=DEFAULT_RETRIES,
                        help='further attempts of a bag whose worker died')
    parser.add_argument('--task-per-bag', action='store_true',
                        help='one Ray task per bag, each loading the checkpoint, instead of one '
                             'actor per worker that loads it once')
    add_engine_arguments(parser, 'bags')
    add_output_arguments(parser)
    return parser


def main(argv: Optional[list] = None) -> int:
    """Entry point of ``run_fleet``; 0 all done, 1 a bag failed (named), 2 bad input."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        if args.npz_points and not args.npz:
            raise UsageError('--npz-points needs --npz')
        if args.retries < 0 or args.max_frames < 0:
            raise UsageError(f'--retries and --max-frames must be >= 0, got {args.retries!r} '
                             f'and {args.max_frames!r}')
        engine_options = options_from_args(args)
        settings = load_settings(args.params_file, args.param,
                                 warn=lambda line: print(f'{PROG}: {line}', file=sys.stderr))
        options = FleetOptions(out=args.out, npz=args.npz, npz_points=args.npz_points,
                               storage=args.storage, compress=args.compress,
                               overwrite=args.overwrite, max_frames=args.max_frames,
                               retries=args.retries, task_per_bag=args.task_per_bag,
                               progress=not args.no_progress)
        summary = run_fleet(find_bags(args.bags), settings, options, engine_options)
        if summary['failed_bags']:
            print(f'{PROG}: {len(summary["failed_bags"])} bag(s) failed: '
                  f'{", ".join(repr(n) for n in summary["failed_bags"])} (errors in '
                  f'{summary["manifest"]})', file=sys.stderr)
            return EXIT_FAILURE
        return 0

    return run_main(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
