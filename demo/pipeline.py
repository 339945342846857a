"""`visynth demo`: the sim-to-real loop in one command — data, sparse depth, IMU check, SML training,
GA vs GA+SML on held-out scenes under three conditions, and a report (demo.report).

Stages, in order; each writes ``DIR/stages/<stage>.json`` (atomically) when its outputs are complete, and a
re-run skips every stage that has one, so a killed run started again finishes with the same numbers:

    data     `visynth dataset build` of the profile's ``data`` config (train / test split by scene) and, when bpy
             is installed, of its ``blender`` config (new scenes rendered with Cycles); the build resumes itself
    sparse   `visynth sparsify` with the profile's recipes: VINS-style points from ground truth on every
             sequence, XIVO-style triangulated points (VIO-like error) on the test sequences
    imu      `visynth imu check` (GTSAM preintegration against ground truth) on one test sequence, and the
             `visynth imu allan` fit on a still recording of that sequence's IMU preset
    train    `visynth train` on the train split (a killed training starts again from scratch, so a resumed
             run gives the numbers an uninterrupted one gives)
    eval     `visynth eval`, GA only and GA+SML on the same pixels, on each test set
    report   DIR/report.md and the self-contained DIR/report.html (always rewritten)

Profiles (demo/profiles/*.yaml, package data; demo.settings): ``full`` (default), ``quick`` (``--quick``) and ``tiny``
(the test suite's, hidden). The settings a run was started with are kept in DIR/demo.json; another profile, seed or
monocular model in the same DIR is refused.
"""

from __future__ import annotations

import dataclasses
import json
import resource
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm import tqdm

import visynth.vio  # noqa: F401  (registers the "vio" depth source the vio recipe uses)
from visynth.base.errors import InputError
from visynth.base.io import atomic_path, atomic_write, claim_output
from visynth.base.parallel import run_jobs
from visynth.demo.evaluate import demo_eval
from visynth.demo.report import change_text, imu_check_figure, save_png, write_report
from visynth.demo.settings import (
    DEMO_FILE,
    METRICS_FILE,
    Demo,
    DemoConfig,
    blender_available,
    load_profile,
    read_json,
    sequences_of,
)
from visynth.demo.temporal import TEMPORAL_TEST_SET, temporal_eval
from visynth.eval.transfer import GA_FAILS_IABSREL, GA_FAILS_SCORED
from visynth.imu_synth.allan import allan_deviation, fit_allan, plot_allan
from visynth.imu_synth.formats import write_euroc_imu_csv
from visynth.imu_synth.kinematics import MotionSample
from visynth.imu_synth.params import read_imu_yaml
from visynth.imu_synth.simulate import simulate_imu
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import load_config
from visynth.sim.imu import check
from visynth.sim.sparse.stats import finite_median
from visynth.sim.sparse.store import sparsify_sequence
from visynth.training.cli import quiet_lightning
from visynth.training.mono.spec import MonoChoice
from visynth.training.trainer import load_config as load_train_config
from visynth.training.trainer import run_training

STAGES = ("data", "sparse", "imu", "train", "eval", "report")


# ------------------------------------------------------------------------------------------- stages


@dataclass(frozen=True)
class StageTime:
    stage: str
    wall_s: float
    cpu_s: float  # this process and its finished children (build workers)
    skipped: bool  # done by an earlier run; its times are that run's


def _cpu_seconds() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _stage_file(demo: Demo, stage: str) -> Path:
    return demo.path("stages", f"{stage}.json")


def _write_json(path: Path, value: Any) -> None:
    atomic_write(path, json.dumps(value, indent=2, sort_keys=True, default=str) + "\n")


def stage_data(demo: Demo, progress: bool) -> dict:
    """Build the datasets through `visynth dataset build`'s code (it resumes an interrupted build)."""
    built = {}
    names = ["data"] + (["blender"] if blender_available() else [])
    for name in names:
        settings = dict(demo.settings[name])
        settings["seed"] = demo.config.seed + int(settings.pop("seed_offset", 0))
        path = demo.config_file(name)
        atomic_write(path, yaml.safe_dump(settings, sort_keys=False))
        summary = build(load_config(path), demo.dataset_dir(name), workers=demo.config.workers, progress=progress)
        if summary.failed:
            failures = "; ".join(f"{sid}: {error}" for sid, error in summary.failures)
            raise InputError(
                f"{demo.dataset_dir(name)}: {summary.failed} sequence(s) failed ({failures}); "
                "re-run the demo to retry them"
            )
        built[name] = {
            "sequences": summary.total,
            "config": demo.rel(path),
            "command": f"visynth dataset build --config {path} --out {demo.dataset_dir(name)}",
        }
    return {"datasets": built, "blender": "blender" in names}


def sparsify_job(seq: Path, recipe) -> tuple[str, float]:
    """One sparse set of one sequence (a worker's job, also the scripts' that re-score a demo on new scenes); returns
    the set's name and its mean points per frame."""
    summary = sparsify_sequence(
        seq, recipe.name, recipe.pattern, recipe.points, recipe.source, pattern_params=recipe.params, progress=False
    )
    return recipe.name, float(summary.get("points_per_frame", {}).get("mean", 0.0))


def stage_sparse(demo: Demo, progress: bool) -> dict:
    """Store the profile's sparse sets (`visynth sparsify`'s code; a set already made with the same recipe is kept)."""
    recipes = demo.recipes()
    # The training mix's sources on every sequence (the SML trains on them); the rest on the test split only.
    mixed = set(demo.train_mix())
    jobs = [(seq, recipes[key]) for key in recipes if key in mixed for seq in sequences_of(demo, "data")]
    jobs += [
        (seq, recipes[key]) for key in ("xivo", "vio") if key not in mixed for seq in sequences_of(demo, "data", "test")
    ]
    if blender_available():
        jobs += [(seq, recipes["vins"]) for seq in sequences_of(demo, "blender")]
    points: dict[str, list[float]] = {}
    for name, mean in run_jobs(sparsify_job, jobs, demo.processes(), desc="sparse", progress=progress):
        points.setdefault(name, []).append(mean)
    return {"sets": len(jobs), "mean_points_per_frame": {k: sum(v) / len(v) for k, v in points.items()}}


def stage_imu(demo: Demo, progress: bool) -> dict:
    """GTSAM preintegration check on one test sequence, and the Allan fit of a still recording of its IMU."""
    bar = tqdm(total=4, desc="imu", unit="step", disable=not progress)
    sequence = sequences_of(demo, "data", "test")[0]
    errors = check(sequence)
    save_png(imu_check_figure(errors, sequence.name), demo.path("imu", "check.png"))
    bar.update()
    params = read_imu_yaml(sequence / "imu" / "imu0.yaml")
    minutes = float(demo.settings["allan_minutes"])
    recording = simulate_imu(StillCamera(60.0 * minutes), None, params.update_rate, params, demo.config.seed)
    csv = demo.path("imu", "still_imu0.csv")
    with atomic_path(csv) as tmp:
        write_euroc_imu_csv(tmp, recording.timestamps, recording.gyro, recording.accel)
    bar.update()
    fits, curves = {}, {}
    for name, values in (("gyro", recording.gyro), ("accel", recording.accel)):
        curve = allan_deviation(values, params.update_rate)
        fit = fit_allan(curve)
        curves[name] = (curve, fit)
        fits[name] = {
            "noise_density": float(np.mean(fit.noise_density)),
            "random_walk": float(np.mean(fit.random_walk)),
        }
        bar.update()
    bar.close()
    allan_png = demo.path("imu", "allan.png")
    plot_allan(
        curves,
        allan_png,
        title=f"Allan deviation of a still {params.name} IMU, {minutes:g} min at {params.update_rate:g} Hz",
    )
    preset = {
        "gyro": {"noise_density": params.gyroscope_noise_density, "random_walk": params.gyroscope_random_walk},
        "accel": {"noise_density": params.accelerometer_noise_density, "random_walk": params.accelerometer_random_walk},
    }
    return {
        "sequence": demo.rel(sequence),
        "check": {
            "intervals": int(len(errors.rotation_rad)),
            "rotation_rad": {"mean": float(np.mean(errors.rotation_rad)), "max": float(np.max(errors.rotation_rad))},
            "position_m": {"mean": float(np.mean(errors.position_m)), "max": float(np.max(errors.position_m))},
            "velocity_m_s": {"mean": float(np.mean(errors.velocity_m_s)), "max": float(np.max(errors.velocity_m_s))},
        },
        "allan": {"minutes": minutes, "rate_hz": float(params.update_rate), "fit": fits, "preset": preset},
        "commands": [f"visynth imu check {sequence}", f"visynth imu allan {csv} --out {allan_png}"],
    }


class StillCamera:
    """A camera at rest at the origin for ``duration`` seconds (imu_synth.kinematics.MotionSource): what an
    Allan-variance recording is — the sensor on a table, so only its noise and bias drift remain."""

    def __init__(self, duration: float) -> None:
        self.t_start, self.t_end = 0.0, float(duration)

    def evaluate(self, t):
        n, zeros = len(t), np.zeros((len(t), 3))
        return MotionSample(
            np.asarray(t, float), np.broadcast_to(np.eye(3), (n, 3, 3)), zeros, zeros, zeros, zeros, zeros
        )


def train_config_mapping(demo: Demo) -> dict:
    """The `visynth train` config of the demo: the profile's ``train`` section plus its data and mono."""
    mono = MonoChoice.parse(demo.mono(), demo.config.seed)
    mapping = json.loads(json.dumps(demo.settings["train"]))  # a deep copy
    data = mapping.setdefault("data", {})
    recipes = demo.recipes()
    mix = demo.train_mix()
    data["train"] = {
        "kind": "visynth",
        "root": str(demo.dataset_dir("data")),
        "split": "train",
        # The mix (issue 28 §3): each training sample draws one of the sources, equal weights.
        "sparse": [recipes[key].name for key in mix] if len(mix) > 1 else recipes[mix[0]].name,
    }
    data["mono"] = {"name": mono.name, "options": mono.options}
    data["cache_dir"] = str(demo.path("train_cache"))
    mapping.setdefault("trainer", {})["out_dir"] = str(demo.path("train"))
    # Every seed trains on the one cache drawn from the demo's seed: a hand-run `seed: K` is the demo's seed K.
    mapping["seed"] = mapping["data_seed"] = demo.config.seed
    return mapping


def train_job(config, seed: int, data_seed: int, out: Path, progress: bool) -> dict:
    """One training seed (a worker's job, also scripts/demo_retrain.py's): `visynth train` with ``seed``; returns its
    checkpoint and progress."""
    trainer = dataclasses.replace(config.trainer, progress_bar=progress, out_dir=str(out))
    seeded = dataclasses.replace(config, trainer=trainer, seed=seed, data_seed=data_seed)
    result = run_training(seeded, progress=progress, report=False)  # stage_train printed the cache's report
    # Lightning ends fit() quietly on SIGTERM; a stage record must never call a cut-short training complete.
    t = config.trainer
    finished = (t.max_steps > 0 and result.global_step >= t.max_steps) or result.epoch >= t.max_epochs
    if not finished:
        raise InputError(
            f"{out}: training stopped early (epoch {result.epoch}, step {result.global_step}; interrupted?); "
            "run the demo again to train from the start"
        )
    kept = sorted((out / "checkpoints").glob("*.ckpt"))
    if not kept:
        raise InputError(f"{out}: training produced no checkpoint")
    return {
        "seed": seed,
        "checkpoint": kept[-1],
        "epoch": result.epoch,
        "global_step": result.global_step,
        "log_dir": result.log_dir,
    }


def stage_train(demo: Demo, progress: bool) -> dict:
    """One `visynth train` per training seed (demo seed + k), on the mix, side by side; every seed shares one cache,
    made first, here."""
    path = demo.config_file("train")
    atomic_write(path, yaml.safe_dump(train_config_mapping(demo), sort_keys=False))
    config = load_train_config(path)
    # A training killed part-way starts again from scratch: resuming mid-run would draw other batches than an
    # uninterrupted run, and the demo promises the same numbers either way. The cache (atomic) is kept.
    shutil.rmtree(demo.path("train"), ignore_errors=True)
    run_training(config, precompute_only=True, progress=progress)
    processes = demo.train_processes()
    # Side by side, each bar would overwrite the others': the stage's own bar counts finished seeds instead.
    alone = progress and (processes == 1 or len(demo.train_seeds()) == 1)
    jobs = [(config, seed, config.data_seed, demo.path("train", f"seed{seed}"), alone) for seed in demo.train_seeds()]
    quiet = None if progress else quiet_lightning
    runs = run_jobs(train_job, jobs, processes, desc="train seeds", progress=progress and not alone, setup=quiet)
    for run in runs:
        run["checkpoint"] = demo.rel(run["checkpoint"])
        run["log_dir"] = demo.rel(run["log_dir"]) if run["log_dir"] else None
    return {
        "runs": runs,
        "sparse": [demo.recipes()[key].name for key in demo.train_mix()],
        "config": demo.rel(path),
        "command": f"visynth train --config {path}  # with seed: K for each K in {demo.train_seeds()}",
    }


def stage_eval(demo: Demo, progress: bool) -> dict:
    """`visynth eval` on every test set and training seed, side by side; results land in DIR/eval/<set>/seed<k>/.
    Seed k's checkpoint is scored under the stand-in drawn from k (Demo.mono). The first seed's runs draw the error
    maps; the first seed's run of the VIO shift (TEMPORAL_TEST_SET) adds the temporal metrics, keeps its predictions
    and is run again with temporal GA (demo.temporal)."""
    runs = read_json(_stage_file(demo, "train"), "train stage record")["runs"]
    recipes = demo.recipes()
    jobs, keys = [], []
    for test in demo.test_sets():
        sparse = recipes[test.sparse].name
        dataset = demo.dataset_dir(test.dataset)
        for k, run in enumerate(runs):
            checkpoint = demo.path(run["checkpoint"])
            temporal_first = test.key == TEMPORAL_TEST_SET and k == 0
            options = {
                "dataset": dataset,
                "sparse": sparse,
                "checkpoint": checkpoint,
                "folder": demo.eval_dir(test.key, run["seed"]),
                "draw": run["seed"],
                # The report reads only the first seed's error maps and the VIO shift's first seed's temporal
                # metrics; the other runs only score.
                "figures": int(demo.settings["figures"]) if k == 0 else 0,
                "save_predictions": temporal_first,
                "temporal": temporal_first,
                "progress": False,
            }
            jobs.append((demo, options))
            keys.append((test.key, str(run["seed"])))
            if temporal_first:  # the same test set with causal temporal GA (demo.temporal)
                jobs.append((demo, {"test": test, "checkpoint": checkpoint, "sparse": sparse, "dataset": dataset}))
                keys.append((f"{test.key}_temporal_ga", str(run["seed"])))
    done: dict = {}
    for (key, seed), record in zip(
        keys,
        run_jobs(
            eval_job,
            jobs,
            demo.processes(),
            desc="eval",
            progress=progress,
            setup=None if progress else quiet_lightning,
        ),
    ):
        done.setdefault(key, {})[seed] = record
    return done


def eval_job(demo: Demo, options: dict) -> dict:
    """One evaluation (a worker's job, also the scripts' that re-score a demo): a test set and seed, or the
    temporal-GA run (its options name the test)."""
    if "test" in options:
        return temporal_eval(demo, progress=False, **options)
    return demo_eval(demo, **options)


STAGE_FUNCTIONS: dict[str, Callable[[Demo, bool], dict]] = {
    "data": stage_data,
    "sparse": stage_sparse,
    "imu": stage_imu,
    "train": stage_train,
    "eval": stage_eval,
}


# ------------------------------------------------------------------------------------------- metrics


def scene_changes(frames_per_seed: list[list[dict]]) -> dict[str, dict]:
    """Per held-out scene (a frame's name is split/scene/sequence/index): its scored frames, GA's iRMSE over them
    (the mean over the seeds, each under its own stand-in draw) and GA+SML's iRMSE change against that seed's GA,
    the mean and sd over the training seeds, and the medians of its frames' hull coverage and Clark-Evans index (the
    same points for every seed). The headline rests on a few held-out scenes; this says how far they differ from
    each other, and beside what spread of points."""
    by_scene: dict[str, dict] = {}
    for frames in frames_per_seed:
        scored: dict[str, list[dict]] = {}
        for f in frames:
            if f.get("scored") and f.get("ga_irmse") is not None and f.get("sml_irmse") is not None:
                scored.setdefault(f["name"].split("/")[1], []).append(f)
        for scene, fs in scored.items():
            if scene not in by_scene:  # the frames and points are the same for every seed
                spread = {key: finite_median([f.get(key) for f in fs]) for key in ("coverage", "clark_evans")}
                by_scene[scene] = {"frames": len(fs), **spread, "ga": [], "reductions": []}
            by_scene[scene]["ga"].append(float(np.mean([f["ga_irmse"] for f in fs])))
            by_scene[scene]["reductions"].append(frames_change(fs))
    out = {}
    for scene in sorted(by_scene):
        e = by_scene[scene]
        ga, r = e.pop("ga"), e.pop("reductions")
        out[scene] = {**e, "ga_irmse": float(np.mean(ga)), **change_entry(r)}
    return out


def frames_change(frames: list[dict]) -> float | None:
    """GA+SML's iRMSE change against GA over the frames both scored (per image, then over images)."""
    both = [f for f in frames if f.get("scored") and f.get("ga_irmse") is not None and f.get("sml_irmse") is not None]
    if not both:
        return None
    return 1.0 - float(np.mean([f["sml_irmse"] for f in both])) / float(np.mean([f["ga_irmse"] for f in both]))


def change_entry(changes: list[float]) -> dict:
    """Changes (one per seed) as metrics.json holds them, the shape change_text reads: mean, and sd over two or more."""
    return {"irmse_reduction": float(np.mean(changes)), "irmse_reduction_sd": _sd(changes)}


def mean_summaries(per_seed: list[dict]) -> dict:
    """Each method's summary (results.json's ``summaries``) over the training seeds: every mean averaged over the
    seeds (None where a seed has none), the fewest frames scored, and the image counts (the same frames for every
    seed). GA differs between seeds only by their stand-in draws."""
    out = {}
    for method, first in per_seed[0].items():
        summaries = [seed[method] for seed in per_seed if method in seed]
        means = {}
        for key in first.get("means", {}):
            values = [s.get("means", {}).get(key) for s in summaries]
            means[key] = None if None in values else float(np.mean(values))
        out[method] = {**first, "means": means, "n_scored": min(s.get("n_scored", 0) for s in summaries)}
    return out


def _sd(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def collect_metrics(demo: Demo) -> dict:
    """DIR/metrics.json: per test set and training seed, each method's means and image counts, straight from its
    results.json, the `--mono` its evaluation ran and the iRMSE change of GA+SML against GA; over the seeds, each
    method's means (mean_summaries) and the change's mean and sd; per set, "N of M frames scored" and GA's own
    iAbsRel (both over the seeds' draws), the sparse points per frame, the change per held-out scene and the
    standard error of their mean (sd over the scenes / sqrt(scenes)), and whether GA itself fails there
    (eval.transfer's rule: such a set is degenerate, never better or worse)."""
    seeds = demo.train_seeds()
    sets = {}
    for test in demo.test_sets():
        per_seed, frames_per_seed = [], []
        for seed in seeds:
            path = demo.eval_dir(test.key, seed) / "results.json"
            results = read_json(path, "evaluation results")
            frames_per_seed.append(results.get("frames", []))
            summaries = results.get("summaries", {})
            ga, sml = summaries.get("GA only", {}).get("means", {}), summaries.get("GA+SML", {}).get("means", {})
            # The spec the evaluation ran, from its own record: a run resumed under other code cannot misreport it.
            mono = results.get("config", {}).get("mono", {}).get("choice")
            run = {"seed": seed, "mono": mono, "methods": summaries, "results": demo.rel(path)}
            if ga.get("irmse") and sml.get("irmse") is not None:
                run["irmse_reduction"] = 1.0 - sml["irmse"] / ga["irmse"]
            per_seed.append(run)
        frames = frames_per_seed[0]  # the same frames and points for every seed
        methods = mean_summaries([run["methods"] for run in per_seed])
        ga = methods.get("GA only", {})
        scored, total = int(ga.get("n_scored", 0)), len(frames)
        iabsrel = ga.get("means", {}).get("iabsrel")
        why = []
        if iabsrel is None or not iabsrel <= GA_FAILS_IABSREL:
            why.append(f"GA iAbsRel {'—' if iabsrel is None else f'{iabsrel:.3f}'} > {GA_FAILS_IABSREL}")
        if scored < GA_FAILS_SCORED * total or total == 0:
            why.append(f"{scored} of {total} frames scored (< {GA_FAILS_SCORED:.0%})")
        reductions = [r["irmse_reduction"] for r in per_seed if "irmse_reduction" in r]
        entry = {
            "title": test.title,
            "condition": test.condition,
            "sparse": demo.recipes()[test.sparse].name,
            "methods": methods,  # over the seeds: GA under each seed's own stand-in draw
            "results": per_seed[0]["results"],
            "seeds": per_seed,
            "frames_scored": scored,
            "frames_total": total,
            "ga_iabsrel": iabsrel,
            "points_per_frame": float(np.mean([f["points"] for f in frames])) if frames else None,
            "degenerate": "; ".join(why) or None,
            "scenes": scene_changes(frames_per_seed),
        }
        if reductions:
            entry.update(change_entry(reductions))
            # The seeds' sd leaves out which scenes happen to be held out, which moves the figure more.
            per_scene = [s["irmse_reduction"] for s in entry["scenes"].values()]
            sd = _sd(per_scene)
            entry["irmse_reduction_scene_se"] = None if sd is None else sd / float(np.sqrt(len(per_scene)))
        sets[test.key] = entry
    return {"test_sets": sets, "seeds": seeds, "identity": demo.identity(), "mono": demo.mono()}  # training's mono


# ------------------------------------------------------------------------------------------- the run


@dataclass(frozen=True)
class DemoResult:
    out: Path
    metrics: dict
    times: list[StageTime]
    report_md: Path
    report_html: Path

    def summary_line(self) -> str:
        total = sum(t.wall_s for t in self.times)
        sets = self.metrics["test_sets"]

        def change(s):
            return "degenerate (GA itself fails)" if s.get("degenerate") else change_text(s)

        changes = ", ".join(f"{key.replace('_', ' ')} {change(s)}" for key, s in sets.items() if "irmse_reduction" in s)
        n = len(self.metrics.get("seeds", []))
        over = f"mean ± sd over {n} training seeds" if n != 1 else "one training seed"
        return (
            f"visynth demo: iRMSE of GA+SML against GA on held-out scenes ({over}): {changes or 'not measured'}; "
            f"{total:.0f} s in all; report {self.report_md}"
        )


def _check_identity(demo: Demo) -> None:
    path = demo.path(DEMO_FILE)
    wanted = demo.identity()
    if path.is_file():
        found = read_json(path, "demo settings").get("identity")
        if found != wanted:
            raise InputError(
                f"{demo.out}: holds a demo run with other settings ({found}); this run asks for {wanted}. "
                "Use another --out, or delete the folder"
            )
    elif demo.out.is_dir() and any(p for p in demo.out.iterdir() if not p.name.startswith(".")):
        raise InputError(f"{demo.out}: the folder is not empty and holds no {DEMO_FILE}; choose an empty or new --out")
    _write_json(path, {"identity": wanted, "settings": demo.settings})


def run_demo(config: DemoConfig, progress: bool = True) -> DemoResult:
    demo = Demo(config, load_profile(config.profile))
    MonoChoice.parse(demo.mono(), config.seed)  # a bad --mono fails before anything is written
    demo.recipes()
    claim_output(config.out, "--out")
    _check_identity(demo)
    times_path = demo.path("stages", "times.json")
    recorded = read_json(times_path, "stage times") if times_path.is_file() else {}
    times: list[StageTime] = []
    for stage, function in STAGE_FUNCTIONS.items():
        marker = _stage_file(demo, stage)
        if marker.is_file():
            old = recorded.get(stage, {})
            times.append(StageTime(stage, float(old.get("wall_s", 0.0)), float(old.get("cpu_s", 0.0)), True))
            continue
        if progress:
            print(f"[demo] stage {stage}", flush=True)
        wall, cpu = time.perf_counter(), _cpu_seconds()
        record = function(demo, progress)
        elapsed = StageTime(stage, time.perf_counter() - wall, _cpu_seconds() - cpu, False)
        _write_json(marker, record)
        recorded[stage] = {"wall_s": elapsed.wall_s, "cpu_s": elapsed.cpu_s}
        _write_json(times_path, recorded)
        times.append(elapsed)
    wall, cpu = time.perf_counter(), _cpu_seconds()
    metrics = collect_metrics(demo)
    _write_json(demo.path(METRICS_FILE), metrics)
    md, html = write_report(demo, metrics, times)
    times.append(StageTime("report", time.perf_counter() - wall, _cpu_seconds() - cpu, False))
    recorded["report"] = {"wall_s": times[-1].wall_s, "cpu_s": times[-1].cpu_s}
    _write_json(times_path, recorded)
    return DemoResult(config.out, metrics, times, md, html)
