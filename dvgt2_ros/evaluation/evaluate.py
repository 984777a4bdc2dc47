# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""evaluate: score DVGT-2 on converted bags against the ground truth they carry.

    evaluate BAG_OR_FOLDER [...] --params-file config/nuscenes.yaml [-p NAME:=VALUE ...]
             --out DIR [--results-npz existing.npz]
    evaluate --results FLEET_DIR --out DIR [--workers N | --address ADDR]

For every bag (a folder of bags means every sub-folder holding a ``metadata.yaml``) the node's
pipeline is run offline with :func:`dvgt2_ros.ros.runner.run` (point maps kept), or the per-frame
results of an earlier ``run_bag --npz ... --npz-points`` are read, and each scene is scored
against the ground truth the converters wrote. This module is the command line only; the work is
done by, in order:

    ground_truth   read a bag's ground truth (GroundTruth, read_ground_truth)
    results        load per-frame results (load_results, segments)
    scoring        score one scene: planning, ego pose, depth, NAVSIM (evaluate_scene)
    report         write metrics.csv, metrics.json, summary.md, figures, trajectory.json
    columns        the columns of metrics.csv and their units

Outputs under ``--out``: ``metrics.csv`` (one row per scene and a ``mean`` row: the unweighted
mean over scenes of each metric, the sum of each ``n_*`` count), ``metrics.json`` (the rows,
units, conventions, the summary and the settings, the checkpoint or ``'untrained'``),
``summary.md``, ``<scene>_trajectory.png`` and ``<scene>_depth.png``, ``trajectory.json``.
Without a checkpoint the tiny model runs with random weights: the outputs say so, loudly.
``--results FLEET_DIR`` scores a ``run_fleet --npz --npz-points`` output instead, one
:class:`ScoreJob` per bag through :func:`score_job`, in parallel on Ray: that option belongs to
the installed ``evaluate`` executable, :mod:`dvgt2_ros.fleet.evaluate` (this layer cannot import
Ray), which reuses this parser, the scoring and :func:`report` unchanged.
Exit codes: 0 done, 2 bad arguments or input (a bag, a results npz, a parameter), 1 internal
failure (:mod:`dvgt2_ros.cli`).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import sys
import tempfile
from typing import Optional

from dvgt2_ros.cli import EXIT_USAGE, run_main, UsageError
from dvgt2_ros.evaluation.columns import AUC_THRESHOLD_DEG
from dvgt2_ros.evaluation.errors import EvaluationError
from dvgt2_ros.evaluation.ground_truth import read_ground_truth
from dvgt2_ros.evaluation.report import (describe_model, REPORT_FILES, untrained_note,
                                         write_outputs)
from dvgt2_ros.evaluation.results import load_provenance, load_results
from dvgt2_ros.evaluation.scoring import CLOUD_POINTS, evaluate_scene, SceneResult
from dvgt2_ros.ros.runner import run as run_bag
from dvgt2_ros.runtime.settings import load_settings, parse_overrides, Settings
from tqdm import tqdm

PROG = 'evaluate'


def find_bags(paths) -> list[Path]:
    """Expand the command-line paths into bags.

    A path holding ``metadata.yaml`` (or a .mcap / .db3 file) is a bag; any other folder stands
    for its sub-folders that hold a ``metadata.yaml``, in name order.

    Args:
        paths: bag or folder paths.

    Returns:
        The bag paths, in order, without repeats.

    Raises:
        EvaluationError: a path does not exist, or a folder holds no bag.
    """
    bags: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise EvaluationError(f'bag {str(path)!r} does not exist')
        if path.is_file() or (path / 'metadata.yaml').is_file():
            found = [path]
        else:
            found = sorted(p for p in path.iterdir()
                           if p.is_dir() and (p / 'metadata.yaml').is_file())
            if not found:
                raise EvaluationError(f'{str(path)!r} is neither a bag (no metadata.yaml) nor a '
                                      'folder of bags')
        bags += [p for p in found if p not in bags]
    return bags


def _scene_names(bags: list[Path]) -> list[str]:
    """Return one unique scene name per bag (the folder name, or the file stem)."""
    names: list[str] = []
    for bag in bags:
        name = bag.stem if bag.is_file() else bag.name
        candidate, k = name, 2
        while candidate in names:
            candidate, k = f'{name}_{k}', k + 1
        names.append(candidate)
    return names


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``evaluate``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Score DVGT-2 on converted bags (nuscenes_to_bag --lidar, openscene_to_bag) '
                    'against their ground truth: planning L2 (ST-P3 and UniAD conventions) and '
                    'collision rate, ego-pose AUC@30, LiDAR depth Abs Rel / delta<1.25, point '
                    'cloud accuracy / completeness, NAVSIM trajectory.json. Writes metrics.csv, '
                    'metrics.json, summary.md and figures.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog='Example: evaluate bags/ --params-file config/nuscenes.yaml '
               '-p checkpoint:=dvgt2.pt --out results/eval')
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG_OR_FOLDER',
                        help='bag folder / file, or a folder of bags (its sub-folders with a '
                             'metadata.yaml); at least one')
    parser.add_argument('--params-file', type=Path,
                        help="the node's ROS parameter file (e.g. config/nuscenes.yaml); "
                             'required')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='override one parameter, as with --ros-args -p (repeatable)')
    parser.add_argument('--out', type=Path, required=True, help='output folder')
    parser.add_argument('--results-npz', type=Path,
                        help='score these per-frame results (run_bag --npz --npz-points) instead '
                             'of running the model; one bag only')
    parser.add_argument('--depth-type', choices=('ray', 'z'), default='ray',
                        help="depth compared: 'ray' (Euclidean, DVGT) or 'z'")
    parser.add_argument('--cloud-points', type=int, default=CLOUD_POINTS,
                        help='points kept per cloud for accuracy / completeness')
    parser.add_argument('--max-frames', type=int, default=0,
                        help='score only the first model frames of each bag (0: all)')
    parser.add_argument('--save-npz', action='store_true',
                        help='keep the per-frame results as <out>/<scene>_results.npz (large)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace the metrics of an earlier evaluation in --out')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    return parser


def _settings(args) -> Settings:
    """Return the node settings of the parameter file with the overrides applied."""
    return load_settings(args.params_file, args.param,
                         warn=lambda line: print(f'{PROG}: {line}', file=sys.stderr))


def _evaluate(args, settings: Settings, bags: list[Path]) -> int:
    """Run or load the results of every bag, score them and write the outputs."""
    progress = not args.no_progress
    names = _scene_names(bags)
    source = (f'results npz {str(args.results_npz)!r}' if args.results_npz
              else 'the node pipeline run offline on each bag (run_bag)')
    records = []
    scenes = []
    with tempfile.TemporaryDirectory(prefix='dvgt2-evaluate-') as tmp:
        for bag, name in tqdm(list(zip(bags, names)), desc='bags', unit='bag',
                              disable=not progress or len(bags) < 2):
            gt = read_ground_truth(bag, settings.camera_topics)
            if args.results_npz is not None:
                results = load_results(args.results_npz, args.max_frames)
                records.append(load_provenance(args.results_npz))
            else:
                npz = (args.out / f'{name}_results.npz' if args.save_npz
                       else Path(tmp) / f'{name}.npz')
                records.append(run_bag(bag, settings, None, npz, keep_points=True,
                                       max_frames=args.max_frames, progress=progress,
                                       producer=PROG)['provenance'])
                results = load_results(npz)
            note = untrained_note(describe_model(source, records))
            if note and len(records) == 1:
                tqdm.write(f'{PROG}: WARNING: {note[0]}: {note[1]}', file=sys.stderr)
            scene = score_scene(name, results, gt, settings.camera_topics,
                                depth_type=args.depth_type, cloud_points=args.cloud_points,
                                progress=progress)
            scenes.append(scene)
            tqdm.write(scene_line(scene, bool(note)))
    model = describe_model(source, records, args.results_npz)
    return report(args, scenes, model, settings)


def score_scene(name: str, results: dict, gt, camera_topics, *, depth_type: str,
                cloud_points: int, progress: bool = False) -> SceneResult:
    """Score one scene (:func:`evaluate_scene`), naming the scene in any error.

    Raises:
        EvaluationError: ``scene 'NAME': ...``.
    """
    try:
        return evaluate_scene(name, results, gt, camera_topics, depth_type=depth_type,
                              cloud_points=cloud_points, progress=progress)
    except EvaluationError as exc:
        raise EvaluationError(f'scene {name!r}: {exc}') from None


@dataclasses.dataclass(frozen=True)
class ScoreJob:
    """One scene to score from results on disk: what a parallel scorer sends to a worker.

    Args:
        name: the scene's name (its row).
        bag: the converted bag holding the ground truth.
        npz: the results (``run_bag --npz --npz-points``, or run_fleet's ``<bag>.npz``).
        camera_topics: image topics in view order (the settings the results were made with).
        depth_type: ``'ray'`` or ``'z'``.
        cloud_points: points kept per cloud.
        max_frames: score only the first frames (0: all).
    """

    name: str
    bag: Path
    npz: Path
    camera_topics: tuple
    depth_type: str = 'ray'
    cloud_points: int = CLOUD_POINTS
    max_frames: int = 0


def score_job(job: ScoreJob) -> SceneResult:
    """Read a scene's ground truth and results and score them (one parallel work item).

    Raises:
        EvaluationError: bad ground truth or results, naming the scene or the file.
    """
    gt = read_ground_truth(job.bag, list(job.camera_topics))
    results = load_results(job.npz, job.max_frames)
    return score_scene(job.name, results, gt, list(job.camera_topics),
                       depth_type=job.depth_type, cloud_points=job.cloud_points)


def scene_line(scene: SceneResult, untrained: bool) -> str:
    """Return the one line printed for a scored scene."""
    row = scene.row
    return (f'{PROG}: {row["scene"]}: {row["frames"]} frames; L2 avg 3 s '
            f'{row["l2_avg_3s"]:.3f} m, AUC@{AUC_THRESHOLD_DEG} '
            f'{row[f"pose_auc{AUC_THRESHOLD_DEG}_pct"]:.1f} %, Abs Rel '
            f'{row["depth_abs_rel"]:.3f}' + (' (UNTRAINED)' if untrained else ''))


def report(args, scenes: list[SceneResult], model: dict, settings: Settings) -> int:
    """Write the outputs of scored scenes into ``args.out`` and say so; return 0."""
    written = write_outputs(args.out, scenes, model, settings, args.depth_type,
                            not args.no_progress)
    print(f'{PROG}: {len(scenes)} scene(s) -> {args.out} ({", ".join(sorted(written))})')
    return 0


def check_output_folder(out: Path, overwrite: bool) -> None:
    """Refuse, before any work, an --out that is a file or holds an earlier evaluation.

    Raises:
        UsageError: naming the path (and the files that would be replaced).
    """
    if out.exists() and not out.is_dir():
        raise UsageError(f'--out {str(out)!r} exists and is not a folder')
    earlier = sorted(name for name in REPORT_FILES if (out / name).exists())
    if earlier and not overwrite:
        raise UsageError(f'{str(out)!r} already holds an evaluation ({", ".join(earlier)}); '
                         'pass --overwrite to replace it')


def check_scoring_arguments(args) -> None:
    """Check the scoring options shared by every way of evaluating (UsageError)."""
    if args.cloud_points <= 0 or args.max_frames < 0:
        raise UsageError('--cloud-points must be positive and --max-frames >= 0')


def _run(args) -> int:
    """Check the arguments, find the bags and evaluate them (under :func:`run_main`)."""
    check_scoring_arguments(args)
    if not args.bags:
        raise UsageError('give at least one BAG_OR_FOLDER')
    if args.params_file is None:
        raise UsageError('--params-file is required')
    check_output_folder(args.out, args.overwrite)
    parse_overrides(args.param)   # a malformed -p fails before any bag is read
    bags = find_bags(args.bags)
    if args.results_npz is not None and len(bags) != 1:
        raise UsageError(f'--results-npz needs exactly one bag, got {len(bags)}: '
                         f'{[str(b) for b in bags]!r}')
    return _evaluate(args, _settings(args), bags)


def main(argv: Optional[list] = None) -> int:
    """Entry point of ``evaluate``; returns the exit code (0 ok, 2 bad input, 1 failure)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:   # --help and argparse's usage errors: return, do not exit
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    return run_main(PROG, lambda: _run(args))


if __name__ == '__main__':
    sys.exit(main())
