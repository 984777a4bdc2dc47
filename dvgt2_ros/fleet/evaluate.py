# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""evaluate (the installed executable): the evaluation CLI plus ``--results DIR`` on Ray.

    evaluate BAG_OR_FOLDER [...] --params-file FILE [-p NAME:=VALUE] --out EVAL   (as before)
    evaluate --results DIR --out EVAL [--workers N] [--address ADDR] [--cpus-per-worker C]

``--results DIR`` scores a ``run_fleet --npz --npz-points`` output: the manifest names every
bag, its input bag (the ground truth) and the settings the results were made with; each bag is
one :class:`~dvgt2_ros.evaluation.evaluate.ScoreJob` scored by
:func:`~dvgt2_ros.evaluation.evaluate.score_job` in a Ray task (with ``--workers`` /
``--address``; without them, here, one after the other), and the scenes are aggregated by the
evaluation's own :func:`~dvgt2_ros.evaluation.evaluate.report`, in manifest order -- exactly
what ``evaluate`` writes for the same bags and results.

Why here: :mod:`dvgt2_ros.evaluation` ranks below the fleet and may not import Ray, so the
executable's entry point lives in this thin module, which adds the fleet options to the
evaluation's parser and hands everything else to it unchanged.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Optional

from dvgt2_ros.cli import EXIT_FAILURE, EXIT_USAGE, run_main, UsageError
from dvgt2_ros.evaluation import evaluate as evaluation
from dvgt2_ros.evaluation.errors import EvaluationError
from dvgt2_ros.evaluation.report import describe_model, untrained_note
from dvgt2_ros.evaluation.results import load_provenance
from dvgt2_ros.fleet.engine import add_engine_arguments, Engine, options_from_args
from dvgt2_ros.fleet.errors import FleetError
from dvgt2_ros.fleet.manifest import Manifest
from dvgt2_ros.fleet.pool import Item, run_items
from dvgt2_ros.fleet.run_fleet import output_paths, PROG as RUN_FLEET
from dvgt2_ros.runtime.settings import settings_from_mapping
from tqdm import tqdm

PROG = evaluation.PROG
#: Options that only make sense with --results.
ENGINE_OPTIONS = ('workers', 'address', 'cpus_per_worker')


def build_parser() -> argparse.ArgumentParser:
    """Return the evaluation's parser with ``--results`` and the engine options."""
    parser = evaluation.build_parser()
    parser.add_argument('--results', type=Path, metavar='DIR',
                        help='score a `run_fleet --npz --npz-points` output folder (its '
                             'manifest names the bags and the settings); no BAG_OR_FOLDER, '
                             '--params-file or -p then')
    add_engine_arguments(parser, 'scenes (with --results)')
    parser.add_argument('--retries', type=int, default=2,
                        help='with --results on Ray: further attempts of a scene whose worker '
                             'died')
    return parser


def _fleet_jobs(args) -> tuple[list, list, object]:
    """Return (jobs, provenance records, settings) of the done bags of a run_fleet output.

    Raises:
        FleetError: no manifest, or it has no scored bag.
        EvaluationError: a bag's results lack the point maps.
    """
    manifest = Manifest.load(args.results, RUN_FLEET, must_exist=True)
    options = manifest.data.get('options') or {}
    if not (options.get('npz') and options.get('npz_points')):
        raise EvaluationError(f'{str(manifest.path)!r}: the results were written without '
                              '--npz --npz-points; evaluate needs both')
    settings = settings_from_mapping(manifest.data['settings'])
    entries = [e for e in manifest.entries if e['status'] in ('done', 'skipped')]
    failed = [e['bag'] for e in manifest.entries if e['status'] == 'failed']
    if failed:
        tqdm.write(f'{PROG}: {len(failed)} bag(s) of {str(args.results)!r} failed in run_fleet '
                   f'and are not scored: {", ".join(map(repr, failed))}', file=sys.stderr)
    if not entries:
        raise FleetError(f'{str(manifest.path)!r} lists no bag with results')
    jobs, records = [], []
    for entry in entries:
        npz = output_paths(Path(args.results), entry['bag'], True)['npz']
        jobs.append(evaluation.ScoreJob(
            name=entry['bag'], bag=Path(entry['input']), npz=npz,
            camera_topics=tuple(settings.camera_topics), depth_type=args.depth_type,
            cloud_points=args.cloud_points, max_frames=args.max_frames))
        records.append(load_provenance(npz))
    return jobs, records, settings


def _score_job(_, job: evaluation.ScoreJob):
    """Score one job in a worker (the pool's job; no context)."""
    return evaluation.score_job(job)


def evaluate_results(args) -> int:
    """Score a run_fleet output (see the module docstring); return the exit code.

    Raises:
        UsageError: bags, --params-file, -p, --results-npz or --save-npz given with --results.
        EvaluationError: a scene cannot be scored (named), as in the sequential evaluate.
        FleetError: a bad results folder or engine.
    """
    given = [flag for flag, value in (('BAG_OR_FOLDER', args.bags),
                                      ('--params-file', args.params_file), ('-p', args.param),
                                      ('--results-npz', args.results_npz),
                                      ('--save-npz', args.save_npz)) if value]
    if given:
        raise UsageError(f'--results takes the bags and settings from '
                         f'{str(args.results / "manifest.json")!r}; drop {", ".join(given)}')
    evaluation.check_scoring_arguments(args)
    evaluation.check_output_folder(args.out, args.overwrite)
    jobs, records, settings = _fleet_jobs(args)
    source = f'run_fleet results in {str(args.results)!r} (run_bag on each bag)'
    untrained = untrained_note(describe_model(source, records)) is not None
    scenes = {}

    def show(name: str, scene) -> None:
        scenes[name] = scene
        tqdm.write(evaluation.scene_line(scene, untrained))

    if args.workers is None and args.address is None:
        for job in tqdm(jobs, desc='scenes', unit='scene', disable=args.no_progress):
            show(job.name, evaluation.score_job(job))
    else:
        with Engine(options_from_args(args)) as engine:
            outcomes = run_items([Item(job.name, job) for job in jobs], _score_job,
                                 workers=engine.workers, cpus=engine.cpus_per_worker,
                                 gpus=engine.gpus_per_worker, retries=args.retries,
                                 actors=False)
        for outcome in outcomes:
            if outcome.status == 'done':
                show(outcome.name, outcome.value)
            elif outcome.input_error:    # the scene's own error, as the sequential evaluate
                raise EvaluationError(outcome.error.split(': ', 1)[1])
            else:
                if outcome.details:
                    tqdm.write(outcome.details, file=sys.stderr)
                print(f'{PROG}: failed: scene {outcome.name!r}: {outcome.error} (after '
                      f'{outcome.attempts} attempt(s))', file=sys.stderr)
                return EXIT_FAILURE
    model = describe_model(source, records)
    return evaluation.report(args, [scenes[job.name] for job in jobs], model, settings)


def main(argv: Optional[list] = None) -> int:
    """Entry point of ``evaluate``; returns the exit code (0 ok, 2 bad input, 1 failure)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:   # --help and argparse's usage errors: return, do not exit
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if args.results is not None:
        return run_main(PROG, lambda: evaluate_results(args))
    engine = [f'--{name.replace("_", "-")}' for name in ENGINE_OPTIONS if getattr(args, name)]
    if engine or args.gpus_per_worker:

        def refuse() -> int:
            raise UsageError(f'{", ".join(engine) or "--gpus-per-worker"} only parallelise '
                             '--results (give --results DIR)')

        return run_main(PROG, refuse)
    return evaluation.main(argv)


if __name__ == '__main__':
    sys.exit(main())
