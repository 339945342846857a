"""`visynth demo` end to end on the hidden `tiny` profile (64 x 48, a few frames, two training steps): every number
in report.md equals the metrics files it came from, report.html holds no external reference, finished stages are
skipped, and a run killed during training and started again ends with the same metrics."""

from __future__ import annotations

import base64
import importlib.util
import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.demo.pipeline import run_demo, scene_changes
from visynth.demo.report import DECIMALS, change_text, number, scenes_text
from visynth.demo.settings import DemoConfig, load_profile
from visynth.eval.metrics import METRIC_KEYS
from visynth.sim.dataset.manifest import load_manifest
from visynth.training.sml import read_checkpoint


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "run"
    result = run_demo(DemoConfig(out=out, profile="tiny", seed=0, workers=1), progress=False)
    return out, result


def _script(name: str):
    """scripts/<name>.py (not a package) as a module, and its path."""
    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    script = importlib.util.module_from_spec(spec)
    sys.modules[name] = script  # as an import would: a dataclass looks its module up there
    spec.loader.exec_module(script)
    return path, script


def _script_on(tiny_run, name: str, capsys):
    """The tiny run's folder, scripts/<name>.py's path and module, and the run's metrics.json (output cleared)."""
    out, _ = tiny_run
    path, script = _script(name)
    capsys.readouterr()
    return out, path, script, json.loads((out / "metrics.json").read_text())


def _sections(text: str) -> dict[str, list[list[str]]]:
    """### heading -> the table rows under it (cells stripped)."""
    sections, current = {}, None
    for line in text.splitlines():
        if line.startswith("### "):
            current = sections.setdefault(line[4:].strip(), [])
        elif current is not None and line.startswith("| ") and not line.startswith("| source"):
            current.append([c.strip() for c in line.strip().strip("|").split("|")])
    return sections


def _paragraph(text: str, title: str) -> str:
    """The line under a test set's ### heading (its description and verdict)."""
    lines = text.splitlines()
    return lines[lines.index(f"### {title}") + 2]


def test_report_numbers_come_from_the_results_files(tiny_run):
    out, result = tiny_run
    text = (out / "report.md").read_text()
    metrics = json.loads((out / "metrics.json").read_text())
    sections = _sections(text)
    assert set(metrics["test_sets"]) >= {"training_condition", "sparsity_shift"}
    assert metrics["seeds"] == [0, 1]  # the tiny profile's two training seeds
    for key, entry in metrics["test_sets"].items():
        per_seed = {
            seed: json.loads((out / "eval" / key / f"seed{seed}" / "results.json").read_text())
            for seed in metrics["seeds"]
        }
        assert [run["methods"] for run in entry["seeds"]] == [r["summaries"] for r in per_seed.values()]
        results = per_seed[0]["summaries"]
        # Seed k is scored under the stand-in drawn from k: its own command says so, and GA's depth differs.
        for seed, run in zip(metrics["seeds"], entry["seeds"]):
            command = json.loads((out / "eval" / key / f"seed{seed}" / "done.json").read_text())["command"]
            assert f"--mono {run['mono']} " in command and run["mono"].startswith(f"simulated:{seed}:")
        ga_seeds = [r["summaries"]["GA only"] for r in per_seed.values()]
        if results["GA only"]["n_scored"]:
            assert len({round(g["means"]["irmse"], 6) for g in ga_seeds}) == len(ga_seeds)
        for metric, value in entry["methods"]["GA only"]["means"].items():  # the set's GA: the draws' mean
            values = [g["means"][metric] for g in ga_seeds]
            assert value == (None if None in values else pytest.approx(np.mean(values))), metric
        assert entry["frames_total"] == len(per_seed[0]["frames"])
        assert entry["frames_scored"] == min(g["n_scored"] for g in ga_seeds)
        assert entry["ga_iabsrel"] == entry["methods"]["GA only"]["means"]["iabsrel"]
        rows = [r for r in sections[entry["title"]] if r[0] == "ours"]
        expected = [
            (f"{m} seed {seed}", r["summaries"][m]) for seed, r in per_seed.items() for m in ("GA only", "GA+SML")
        ]
        assert [r[1] for r in rows] == [label for label, _ in expected]
        for row, (_, summary) in zip(rows, expected):
            assert row[2] == str(summary["n_scored"])
            assert row[3:] == [number(summary["means"].get(k), DECIMALS[k]) for k in METRIC_KEYS]
        assert any(r[0].startswith("PAPER") for r in sections[entry["title"]])  # the paper's rows, labelled
        reductions = []
        for r in per_seed.values():
            ga, sml = r["summaries"]["GA only"]["means"]["irmse"], r["summaries"]["GA+SML"]["means"]["irmse"]
            if ga is not None and sml is not None:
                reductions.append(1 - sml / ga)
        if not reductions:  # a test set whose every frame was degenerate (too few sparse points)
            assert results["GA only"]["n_scored"] == 0 and "irmse_reduction" not in entry
            assert entry["degenerate"]  # GA itself fails: reported as degenerate, never better or worse
        else:
            assert entry["irmse_reduction"] == pytest.approx(np.mean(reductions))
            assert entry["irmse_reduction_sd"] == pytest.approx(np.std(reductions, ddof=1))
            held_out = {f["name"].split("/")[1] for f in per_seed[0]["frames"] if f["scored"]}
            assert set(entry["scenes"]) == held_out
            for name, scene in entry["scenes"].items():  # the median over the scene's scored frames
                coverage = [f["coverage"] for f in per_seed[0]["frames"] if f["scored"] and f"/{name}/" in f["name"]]
                assert scene["coverage"] == pytest.approx(np.median(coverage))
            if len(held_out) == 1:  # the tiny profile holds out one scene: its change is the set's
                (scene,) = entry["scenes"].values()
                assert scene["frames"] == entry["frames_scored"]
                assert scene["irmse_reduction"] == pytest.approx(entry["irmse_reduction"])
                assert scene["irmse_reduction_sd"] == pytest.approx(entry["irmse_reduction_sd"])
                assert entry["irmse_reduction_scene_se"] is None  # no spread over one scene
            else:
                changes = [s["irmse_reduction"] for s in entry["scenes"].values()]
                se = np.std(changes, ddof=1) / np.sqrt(len(changes))
                assert entry["irmse_reduction_scene_se"] == pytest.approx(se)
            for name, scene in entry["scenes"].items():
                if not entry["degenerate"]:
                    cells = f"{scene['frames']} frames, {number(scene['ga_irmse'])}, {number(scene['coverage'])}"
                    assert f"{name} ({cells}) {change_text(scene)}" in text
        if entry["degenerate"]:
            assert "better" not in _paragraph(text, entry["title"]) and "worse" not in _paragraph(text, entry["title"])
    head = metrics["test_sets"]["training_condition"]
    percent = f"{number(abs(100 * head['irmse_reduction']), 1)} ± {number(100 * head['irmse_reduction_sd'], 1)} %"
    assert re.search(rf"iRMSE against GA by {re.escape(percent)}", text)
    assert f"{head['frames_scored']} of {head['frames_total']} frames scored" in text
    assert text.splitlines()[2].startswith("**Monocular input: the `simulated` stand-in**")
    assert f"`--mono {metrics['mono']}` in training;" in text and "seed k under draw k" in text  # tiny: 2 seeds
    for heading in (
        "## Train and test geometry",
        "## IMU",
        "## Training",
        "## Runtime",
        "## Commands and configs",
        "## Scale it up",
    ):
        assert heading in text
    assert "visynth demo: iRMSE of GA+SML against GA" in result.summary_line()
    # the temporal table: per-frame and temporal GA, each figure from its own results.json
    assert "## Temporal consistency" in text
    first_seed = metrics["seeds"][0]  # temporal GA runs with the first seed's checkpoint
    for key in metrics["test_sets"]:  # the report reads the first seed's error maps and one temporal run only
        for seed in metrics["seeds"]:
            run = json.loads((out / "eval" / key / f"seed{seed}" / "results.json").read_text())
            assert ("temporal" in run) == (key == "vio_shift" and seed == first_seed)
            assert (out / "eval" / key / f"seed{seed}" / "figures" / "frames.png").is_file() == (seed == first_seed)
    for folder in (f"vio_shift/seed{first_seed}", "vio_shift_temporal_ga"):
        run = json.loads((out / "eval" / folder / "results.json").read_text())
        overall = run["temporal"]["overall"]
        label = "per frame" if folder.startswith("vio_shift/") else run["temporal"]["temporal_ga"]["text"]
        for method in ("GA only", "GA+SML"):
            cells = f"| {label} | {method} | {run['summaries'][method]['means']['irmse']:.2f} |"
            tae = overall[method]["tae"]
            assert cells + (f" {tae:.3f} |" if tae is not None else " — |") in text


def test_scaffold_only_scores_the_frames_and_pixels_eval_scored(tiny_run, capsys):
    """scripts/scaffold_only.py stands GA x the scaffolding where eval's SML stands: its GA column is the demo's
    own evaluation's GA iRMSE on the same test set, for every scaffold option; a bad option is one message."""
    out, _ = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    entry = metrics["test_sets"]["training_condition"]
    path, script = _script("scaffold_only")
    args = ["--dataset", f"visynth:{out}/data/data", "--split", "test", "--sparse", entry["sparse"]]
    args += ["--mono", metrics["mono"], "--seed", "0"]
    options = ["--reach", "0", "--reach", "0.5", "--neighbours", "1", "--neighbours", "5"]
    capsys.readouterr()
    assert run_command(path.name, script.main, [*args, *options]) == 0
    printed = capsys.readouterr().out
    rows = [line.strip("|").split("|") for line in printed.splitlines() if line.startswith(f"| {entry['sparse']}")]
    assert [(r[1].strip(), r[2].strip()) for r in rows] == [("0", "1"), ("0", "5"), ("0.5", "1"), ("0.5", "5")]
    ga = entry["seeds"][0]["methods"]["GA only"]  # metrics["mono"] is the first seed's draw
    assert {r[3].strip() for r in rows} == {f"{ga['n_scored']} of {entry['frames_total']}"}
    assert {float(r[4]) for r in rows} == {round(ga["means"]["irmse"], 2)}
    assert run_command(path.name, script.main, [*args, "--neighbours", "0"]) == 2
    assert capsys.readouterr().err == "scaffold_only.py: error: --neighbours: expected an integer >= 1, got 0\n"


def test_error_budget_corrects_each_surface_by_its_own_scale():
    """scripts/error_budget.py's surface scales: the median of true over GA inverse depth on a surface's pixels,
    so GA off by one factor per surface is made exact on the surfaces named, and left as it was on the others."""
    _, script = _script("error_budget")
    instances = np.repeat(np.array([[3, 3, 7, 7]]), 2, axis=0)
    gt_inv = np.full(instances.shape, 0.5)
    ga_inv = gt_inv * np.where(instances == 3, 1.25, 0.8)
    valid = np.ones(instances.shape, bool)
    np.testing.assert_allclose(ga_inv * script.surface_scales(ga_inv, gt_inv, instances, valid, [3, 7]), gt_inv)
    one = ga_inv * script.surface_scales(ga_inv, gt_inv, instances, valid, [7])
    np.testing.assert_allclose(one[instances == 7], 0.5)
    np.testing.assert_allclose(one[instances == 3], ga_inv[instances == 3])


def test_error_budget_sums_each_kind_of_surface():
    """kind_sums: per kind, the scored pixels and each map's sum over them, as counted by hand; fast_corners marks
    the four corners of a bright square on black, and nothing on a blank image."""
    _, script = _script("error_budget")
    codes = np.array([[0, 0, 1, 2], [1, 1, 2, 2]])
    valid = np.array([[True, False, True, True], [True, True, True, False]])
    unpointed = np.array([[True, True, False, True], [True, False, True, True]])
    squared = np.arange(8.0).reshape(2, 4)
    sums = script.kind_sums(codes, valid, [unpointed, squared], 4)
    np.testing.assert_array_equal(sums[0], [1, 1, 0])
    np.testing.assert_array_equal(sums[1], [3, 1, 2 + 4 + 5])
    np.testing.assert_array_equal(sums[2], [2, 2, 3 + 6])
    np.testing.assert_array_equal(sums[3], [0, 0, 0])
    image = np.zeros((40, 40, 3), np.uint8)
    assert not script.fast_corners(image).any()
    y, x = np.mgrid[0:20, 0:20]
    image[10:30, 10:30] = (120 + 3 * y + 2 * x)[..., None]  # a ramp: equal responses would suppress each other
    corners = np.argwhere(script.fast_corners(image))
    assert len(corners) == 4
    assert all(min(abs(y - a) + abs(x - b) for a in (10, 29) for b in (10, 29)) <= 2 for y, x in corners)


def test_error_budget_scores_the_frames_eval_scored(tiny_run, capsys, tmp_path):
    """scripts/error_budget.py runs eval's own frame path: its GA column is the demo's evaluation's GA iRMSE, its
    GA x scaffolding column scaffold_only's; the shares are shares, and per kind of surface they add up to the
    set's; the figure is a PNG; another kind of dataset, or a figure not named .png, is one message."""
    out, _ = tiny_run
    metrics = json.loads((out / "metrics.json").read_text())
    entry = metrics["test_sets"]["training_condition"]
    args = ["--dataset", f"visynth:{out}/data/data", "--split", "test", "--sparse", entry["sparse"]]
    args += ["--mono", metrics["mono"], "--seed", "0", "--reach", "0.5", "--neighbours", "5"]
    rows = {}
    for name in ("error_budget", "scaffold_only"):
        path, script = _script(name)
        capsys.readouterr()
        assert run_command(path.name, script.main, args) == 0
        (rows[name],) = [
            [c.strip() for c in line.strip("|").split("|")]
            for line in capsys.readouterr().out.splitlines()
            if line.startswith(f"| {entry['sparse']}")
        ]
    budget = rows["error_budget"]
    ga = entry["seeds"][0]["methods"]["GA only"]
    assert budget[1] == f"{ga['n_scored']} of {entry['frames_total']}"
    assert float(budget[3]) == round(ga["means"]["irmse"], 2)
    assert budget[4].split()[0] == rows["scaffold_only"][5]  # the same GA x scaffolding
    for share in (budget[2], budget[5]):
        assert share.endswith(" %") and 0 <= float(share[:-2]) <= 100
    path, script = _script("error_budget")
    assert run_command(path.name, script.main, ["--dataset", "void:/nowhere", "--sparse", "x"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    # --by-kind: with every kind listed, the kinds' shares add up to the set's own (each printed to 0.1 %)
    figure = tmp_path / "budget.png"
    assert run_command(path.name, script.main, [*args, "--by-kind", "1000", "--figure", str(figure)]) == 0
    printed = capsys.readouterr().out
    kinds = [
        [float(c.strip().removesuffix(" %")) for c in line.strip("|").split("|")[1:]]
        for line in printed.split("holding the most of its squared error")[1].splitlines()
        if line.startswith("| ") and ": " in line
    ]
    assert kinds and all(0 <= share <= 100 for row in kinds for share in row[:4])  # (row[4]: corners)
    assert all(row[3] <= row[2] + 0.05 and row[4] >= 0 for row in kinds)  # unpointed error is part of its error
    rounding = 0.05 * len(kinds)
    assert abs(sum(row[0] for row in kinds) - 100) <= rounding
    assert abs(sum(row[2] for row in kinds) - 100) <= rounding
    assert abs(sum(row[3] for row in kinds) - float(budget[5][:-2])) <= rounding + 0.5
    oracle = [line for line in printed.splitlines() if line.startswith("oracle: every whole object")]
    assert len(oracle) == 1 and f"GA {budget[3]}" in oracle[0]
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run_command(path.name, script.main, [*args, "--figure", str(tmp_path / "budget.txt")]) == 2
    assert capsys.readouterr().err.strip().endswith("expected a file name ending in .png")
    assert not (tmp_path / "budget.txt").exists()


def test_track_life_counts_every_track_and_every_reported_point(tiny_run, capsys, tmp_path):
    """scripts/track_life.py: over all kinds, the tracks born are the tracker's distinct live ids and the point-frames
    reported its reported points, counted by running the tracker here; a share is a share; a bad pattern or params
    file is one message with status 2."""
    from visynth.sim.sequence.reader import load_sequence
    from visynth.sim.sparse.trackers import make_tracker

    out, path, script, _ = _script_on(tiny_run, "track_life", capsys)
    (seq,) = sorted((out / "data" / "data" / "test").glob("*/*/meta.json"))[:1]
    assert run_command(path.name, script.main, [str(seq.parent), "--top", "1000"]) == 0
    rows = [line.strip("|").split("|") for line in capsys.readouterr().out.splitlines()[3:]]
    assert rows and all(0 <= float(r[2].strip().removesuffix(" %")) <= 100 for r in rows)
    sequence = load_sequence(seq.parent)
    tracker = make_tracker("xivo", None, np.asarray(sequence.K))
    ids, reported = set(), 0
    for i in range(len(sequence)):
        tracked = tracker.track(sequence[i].rgb)
        ids |= set(tracked.live().ids.tolist())
        reported += len(tracked)
    assert sum(int(r[1]) for r in rows) == len(ids) > 0
    assert sum(int(r[4]) for r in rows) == reported > 0
    assert run_command(path.name, script.main, [str(seq.parent), "--pattern", "grid"]) == 2
    assert "expected vins or xivo" in capsys.readouterr().err
    bad = tmp_path / "params.yaml"
    bad.write_text("pattern_params: {max_tracks: -1}\n")
    assert run_command(path.name, script.main, [str(seq.parent), "--params", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_report_html_is_self_contained(tiny_run):
    out, _ = tiny_run
    html = (out / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", html)
    assert "url(" not in html and "@import" not in html
    md_images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (out / "report.md").read_text())
    embedded = re.findall(r'src="data:image/(?:png|gif);base64,([^"]+)"', html)
    assert len(embedded) == len(md_images) >= 8  # contact sheet, sparse, IMU check, Allan, training, error maps,
    # the held-out sequence's animation and the GA scale plot
    assert 'src="data:image/gif;base64,' in html
    assert any("training" in path for path in md_images)  # the training curves (train/seed<k>/csv/version_N)
    for path, data in zip(md_images, embedded):
        assert base64.b64decode(data) == (out / path).read_bytes()


def test_rerun_skips_finished_stages(tiny_run):
    out, first = tiny_run
    again = run_demo(DemoConfig(out=out, profile="tiny", seed=0), progress=False)
    assert [t.skipped for t in again.times] == [True] * 5 + [False]  # only the report is written again
    assert again.metrics == first.metrics


def test_the_train_config_run_by_hand_with_a_seed_reads_the_demos_cache(tiny_run):
    import dataclasses

    from visynth.training.cache import cache_path
    from visynth.training.trainer import load_config

    out, _ = tiny_run
    config = load_config(out / "configs" / "train.yaml")
    (cached,) = (out / "train_cache").glob("*.h5")
    for seed in (0, 1, 7):  # what `seed: K` in the file gives, as the report's command says
        seeded = dataclasses.replace(config, seed=seed)
        assert cache_path(config.data.cache_dir, seeded.precompute_spec()) == cached


def test_killed_during_training_resumes_to_the_same_metrics(tiny_run, tmp_path):
    out, first = tiny_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    # What a kill during `train` leaves: no train / eval records, no evaluations, a half-written training folder.
    for stage in ("train", "eval"):
        (copy / "stages" / f"{stage}.json").unlink()
    shutil.rmtree(copy / "eval")
    for ckpt in (copy / "train").glob("seed*/checkpoints/*.ckpt"):
        ckpt.write_bytes(b"truncated")
    resumed = run_demo(DemoConfig(out=copy, profile="tiny", seed=0), progress=False)
    assert [t.skipped for t in resumed.times[:3]] == [True] * 3 and not resumed.times[3].skipped
    for key, entry in first.metrics["test_sets"].items():
        for k, run in enumerate(entry["seeds"]):
            for method, summary in run["methods"].items():
                for metric, value in summary["means"].items():
                    again = resumed.metrics["test_sets"][key]["seeds"][k]["methods"][method]["means"][metric]
                    assert again == (None if value is None else pytest.approx(value, rel=5e-5)), (key, method, k)


def test_other_settings_in_the_same_folder_are_refused(tiny_run):
    out, _ = tiny_run
    with pytest.raises(InputError, match="other settings"):
        run_demo(DemoConfig(out=out, profile="tiny", seed=1), progress=False)


def test_bad_settings_fail_before_writing(tmp_path):
    with pytest.raises(InputError, match="profile"):
        DemoConfig(out=tmp_path / "x", profile="huge")
    with pytest.raises(InputError, match="--mono"):
        run_demo(DemoConfig(out=tmp_path / "y", profile="tiny", mono="midas_small:/no/such/weights.pt"), progress=False)
    assert not (tmp_path / "y").exists()
    (tmp_path / "z").mkdir()
    (tmp_path / "z" / "other.txt").write_text("not a demo")
    with pytest.raises(InputError, match="not empty"):
        run_demo(DemoConfig(out=tmp_path / "z", profile="tiny"), progress=False)
    with pytest.raises(InputError, match="is a file"):
        DemoConfig(out=tmp_path / "z" / "other.txt")


def test_profiles_share_one_geometry_per_run():
    for name in ("full", "quick", "tiny"):
        p = load_profile(name)
        h, w = p["train"]["data"]["train_size"]
        assert (p["data"]["width"], p["data"]["height"]) == (p["blender"]["width"], p["blender"]["height"])
        assert h <= p["data"]["height"] and w <= p["data"]["width"] and h % 32 == 0 and w % 32 == 0


def test_stand_in_error_model_reaches_every_stage(tmp_path):
    from visynth.demo.settings import Demo
    from visynth.training.mono.simulated import SimulatedErrors
    from visynth.training.mono.spec import MonoChoice

    demo = Demo(DemoConfig(out=tmp_path / "d", profile="quick", seed=3), load_profile("quick"))
    errors = load_profile("quick")["stand_in_errors"]
    choice = MonoChoice.parse(demo.mono(), 3)
    assert choice.options == {"seed": 3, **errors}
    assert choice.build().errors == SimulatedErrors(**errors)
    assert demo.mono() == demo.mono() and "scale_field" in demo.mono()
    assert demo.mono(7) == demo.mono().replace("simulated:3:", "simulated:7:")  # another draw, the same errors
    with pytest.raises(InputError, match="KEY=NUMBER"):
        MonoChoice.parse("simulated:0:scale_field=big")
    with pytest.raises(InputError, match="bogus"):
        MonoChoice.parse("simulated:0:bogus=1")
    real = Demo(DemoConfig(out=tmp_path / "e", mono="simulated:5"), load_profile("full"))
    assert real.mono() == real.mono(7) == "simulated:5"  # an explicit spec is used as given, for every draw


def test_the_train_stage_runs_seeds_that_outnumber_the_cpus_all_at_once(tmp_path, monkeypatch):
    import visynth.demo.settings
    from visynth.demo.settings import Demo

    full = load_profile("full")
    assert full["train_seeds"] == 3
    for cpus, workers, expected in ((2, None, 3), (1, None, 3), (16, None, 16), (2, 1, 1), (2, 2, 2)):
        monkeypatch.setattr(visynth.demo.settings, "available_cpus", lambda cpus=cpus: cpus)
        demo = Demo(DemoConfig(out=tmp_path / "d", profile="full", workers=workers), full)
        assert demo.train_processes() == expected, (cpus, workers)
        assert demo.processes() == (workers or cpus)  # the other stages keep one job per CPU
    one_seed = Demo(DemoConfig(out=tmp_path / "q", profile="quick"), load_profile("quick"))
    assert len(one_seed.train_seeds()) == 1 and one_seed.train_processes() == 2  # its one seed gets both threads


def test_a_training_cut_short_is_never_recorded_complete(tmp_path, monkeypatch):
    """Lightning ends fit() quietly on SIGTERM; the train stage must fail rather than hand a half-trained SML on."""
    import visynth.demo.pipeline
    from visynth.demo.pipeline import stage_train
    from visynth.demo.settings import Demo
    from visynth.training.trainer import TrainResult

    # One process, so the stage runs its jobs here, where the patched run_training is.
    demo = Demo(DemoConfig(out=tmp_path / "d", profile="tiny", workers=1), load_profile("tiny"))
    (tmp_path / "d" / "train" / "checkpoints").mkdir(parents=True)
    (tmp_path / "d" / "train" / "checkpoints" / "sml.ckpt").write_bytes(b"x")

    def cut_short(config, progress=True, **_):
        (tmp_path / "d" / "train" / "checkpoints").mkdir(parents=True, exist_ok=True)
        (tmp_path / "d" / "train" / "checkpoints" / "sml.ckpt").write_bytes(b"x")
        return TrainResult((), epoch=0, global_step=1, log_dir=None)

    monkeypatch.setattr(visynth.demo.pipeline, "run_training", cut_short)  # the name the stage calls
    with pytest.raises(InputError, match="stopped early"):
        stage_train(demo, progress=False)


def test_quiet_hides_lightnings_info_lines():
    import logging

    from visynth.training.cli import quiet_lightning

    logger = logging.getLogger("lightning.pytorch")
    level = logger.level
    try:
        quiet_lightning()
        # The tips and GPU/TPU lines come from this logger's rank_zero child at INFO.
        assert not logging.getLogger("lightning.pytorch.utilities.rank_zero").isEnabledFor(logging.INFO)
        assert logging.getLogger("lightning.pytorch.utilities.rank_zero").isEnabledFor(logging.WARNING)
    finally:
        logger.setLevel(level)


def test_quiet_silences_lightnings_leafspec_warning_and_no_other():
    import logging
    import warnings

    from lightning.pytorch.utilities._pytree import _tree_flatten

    from visynth.training.cli import quiet_lightning

    logger = logging.getLogger("lightning.pytorch")
    level = logger.level
    try:
        with warnings.catch_warnings(record=True) as seen:  # restores the filters afterwards
            warnings.simplefilter("always")
            _tree_flatten([1, 2])  # what Lightning's CombinedLoader does with the loaders
            if not any("LeafSpec" in str(w.message) for w in seen):
                pytest.skip("this torch and Lightning no longer warn about LeafSpec")
            quiet_lightning()
            seen.clear()
            _tree_flatten([1, 2])
            where = {"filename": "x.py", "lineno": 1, "module": "lightning.pytorch.utilities._pytree"}
            warnings.warn_explicit("another deprecation", FutureWarning, **where)
            warnings.warn_explicit("`isinstance(treespec, LeafSpec)` is deprecated", FutureWarning, "y.py", 1)
        assert [str(w.message) for w in seen] == [
            "another deprecation",
            "`isinstance(treespec, LeafSpec)` is deprecated",
        ]
    finally:
        logger.setLevel(level)


def test_demo_reproduce_judges_each_set_against_the_documented_sd(tiny_run, tmp_path, capsys):
    """scripts/demo_reproduce.py: a fresh mean inside the documented sd reproduces, one outside does not (status
    1), Welch's p is over the two runs' seeds, a degenerate set and a one-seed documented run are not judged, and a
    missing metrics.json is one message with status 2."""
    out, _ = tiny_run
    path, script = _script("demo_reproduce")
    metrics = json.loads((out / "metrics.json").read_text())
    judged, skipped, *_ = metrics["test_sets"]
    metrics["test_sets"][skipped]["degenerate"] = "GA's iAbsRel 0.61 > 0.5"

    def run_against(shift: float, documented_seeds: int = 3) -> tuple[int, dict[str, str], str]:
        """The documented seeds' changes are 19, 20 and 21 % (sd 1 point); the fresh ones are shifted."""
        for name, offset in (("documented", 0.0), ("fresh", shift)):
            seeds = [0.19 + offset, 0.20 + offset, 0.21 + offset][: documented_seeds if name == "documented" else 3]
            metrics["seeds"] = list(range(len(seeds)))
            entry = metrics["test_sets"][judged]
            sd = 0.01 if len(seeds) > 1 else None  # the sd of 19, 20 and 21 %, as the demo writes it
            entry.update(degenerate=None, irmse_reduction=sum(seeds) / len(seeds), irmse_reduction_sd=sd)
            entry["seeds"] = [{"irmse_reduction": value} for value in seeds]
            (tmp_path / name).mkdir(exist_ok=True)
            (tmp_path / name / "metrics.json").write_text(json.dumps(metrics))
        capsys.readouterr()
        status = run_command(path.name, script.main, [str(tmp_path / "documented"), str(tmp_path / "fresh")])
        lines = capsys.readouterr().out.splitlines()
        return status, {line.split(" | ")[0][2:]: line for line in lines if line.startswith("| ")}, lines[-1]

    status, rows, verdict = run_against(0.004)
    assert (status, verdict.split(":")[0]) == (0, "reproduced")
    assert rows[judged].endswith("| -20.0 ± 1.0 % | -20.4 ± 1.0 % | -0.40 pt | yes | 0.65 | -20.2 ± 0.9 % (6 seeds) |")
    assert rows[skipped].endswith("| degenerate | degenerate | — | not judged | — | — |")
    status, rows, verdict = run_against(-0.012)
    assert (status, verdict.split(":")[0]) == (1, "NOT reproduced")
    assert rows[judged].endswith("| -20.0 ± 1.0 % | -18.8 ± 1.0 % | +1.20 pt | no | 0.22 | -19.4 ± 1.1 % (6 seeds) |")
    status, rows, verdict = run_against(0.002, documented_seeds=1)  # --quick: one seed, so no sd to judge by
    assert status == 1
    assert rows[judged].endswith(
        "| -19.0 % (1 seed) | -20.2 ± 1.0 % | -1.20 pt | no sd | — | -19.9 ± 1.0 % (4 seeds) |"
    )
    assert verdict == f"not judged: {tmp_path / 'documented'} has one training seed, so no sd to judge by"
    assert run_command(path.name, script.main, [str(tmp_path / "documented"), str(tmp_path / "absent")]) == 2
    assert capsys.readouterr().err.endswith("absent/metrics.json: the demo's metrics.json not found\n")


def test_demo_reproduce_reads_the_documented_figures_from_the_doc(tiny_run, tmp_path, capsys):
    """A documented block (scripts/demo_doc.py's) reads back as the figures it shows, and a fresh run is judged against
    them as against the documented run's folder, to the block's digits; no per-seed changes, so no Welch test."""
    out, _ = tiny_run
    path, reproduce = _script("demo_reproduce")
    _, doc_script = _script("demo_doc")
    metrics = json.loads((out / "metrics.json").read_text())
    judged, *skipped = metrics["test_sets"]
    for key in skipped:
        metrics["test_sets"][key]["degenerate"] = "GA's iAbsRel 0.61 > 0.5"
    metrics["seeds"] = [0, 1, 2]
    entry = metrics["test_sets"][judged]
    run = entry["seeds"][0]
    for name, seeds in (("documented", [0.19, 0.20, 0.21]), ("fresh", [0.184, 0.194, 0.204])):
        entry.update(degenerate=None, irmse_reduction=sum(seeds) / 3, irmse_reduction_sd=0.01)
        entry["seeds"] = [{**run, "irmse_reduction": value} for value in seeds]
        (tmp_path / name / "stages").mkdir(parents=True)
        (tmp_path / name / "metrics.json").write_text(json.dumps(metrics))
        shutil.copy(out / "stages" / "times.json", tmp_path / name / "stages")
    profile, body = doc_script.figures_block(tmp_path / "documented", "visynth demo --out X", None)
    doc = tmp_path / "demo.md"
    doc.write_text("intro\n")
    doc_script.write_block(profile, body, doc)
    read = doc_script.read_block(profile, doc)
    assert (read["profile"], read["seeds"], set(read["sets"])) == (profile, [0, 1, 2], set(metrics["test_sets"]))
    documented = json.loads((tmp_path / "documented" / "metrics.json").read_text())
    for key, entry in documented["test_sets"].items():
        back = read["sets"][key]
        assert (back["frames_scored"], back["frames_total"]) == (entry["frames_scored"], entry["frames_total"])
        ga = entry["methods"]["GA only"]["means"]["irmse"]
        assert back["methods"]["GA only"]["means"]["irmse"] == pytest.approx(ga, abs=0.005)
        assert back["degenerate"] == entry["degenerate"]
        if not entry["degenerate"]:
            assert back["irmse_reduction"] == pytest.approx(entry["irmse_reduction"], abs=0.0005)
            assert back["irmse_reduction_sd"] == pytest.approx(entry["irmse_reduction_sd"], abs=0.0005)
    capsys.readouterr()
    assert run_command(path.name, reproduce.main, [str(doc), str(tmp_path / "fresh")]) == 0
    rows = {line.split(" | ")[0][2:]: line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")}
    assert rows[judged].endswith("| -20.0 ± 1.0 % | -19.4 ± 1.0 % | +0.60 pt | yes | — | — |")
    assert all(rows[key].endswith("| degenerate | degenerate | — | not judged | — | — |") for key in skipped)
    doc.write_text("no block here\n")
    assert run_command(path.name, reproduce.main, [str(doc), str(tmp_path / "fresh")]) == 2
    assert f"{doc}: no <!-- demo-figures:{profile} --> block" in capsys.readouterr().err


def test_demo_doc_writes_the_run_s_figures_into_its_block_only(tiny_run, tmp_path):
    """scripts/demo_doc.py: one row per test set with metrics.json's frames, change and change per held-out scene,
    written between its profile's markers; the text around the block and another profile's block stay."""
    out, _ = tiny_run
    _, script = _script("demo_doc")
    metrics = json.loads((out / "metrics.json").read_text())
    profile, body = script.figures_block(out, "visynth demo --out X", None)
    assert profile == metrics["identity"]["profile"]
    rows = {line.split(" | ")[0][2:]: line for line in body.splitlines() if line.startswith("| ") and "`" in line}
    assert set(rows) == {key.replace("_", " ") for key in metrics["test_sets"]}
    for key, entry in metrics["test_sets"].items():
        row = rows[key.replace("_", " ")]
        assert f"| {entry['frames_scored']} of {entry['frames_total']} |" in row
        if not entry["degenerate"] and "irmse_reduction" in entry:
            assert f"| {change_text(entry)} |" in row and row.endswith(f"| {scenes_text(entry)} |")
    doc = tmp_path / "demo.md"
    doc.write_text(
        f"before\n<!-- demo-figures:{profile} -->\nold\n<!-- /demo-figures:{profile} -->\nafter\n"
        "<!-- demo-figures:other -->\nkept\n<!-- /demo-figures:other -->\n"
    )
    script.write_block(profile, body, doc)
    text = doc.read_text()
    assert text.startswith(
        f"before\n<!-- demo-figures:{profile} -->\n{body}\n<!-- /demo-figures:{profile} -->\nafter\n"
    )
    assert "old" not in text and "kept" in text


def test_demo_held_out_scores_every_seed_on_new_scenes(tiny_run, tmp_path, capsys):
    """scripts/demo_held_out.py: new scenes of a family entry of their own (so no demo trained on them), all held
    out, scored with every seed's checkpoint; its own-scenes cell is the demo's headline for the set, and a demo of
    another data config is one message with status 2."""
    out, path, script, metrics = _script_on(tiny_run, "demo_held_out", capsys)
    held = tmp_path / "held"
    assert run_command(path.name, script.main, [str(held), str(out), "--scenes", "1", "--workers", "1"]) == 0
    rows = [
        line.strip("| ").split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {out}")
    ]
    rows, coverage_rows = [r for r in rows if len(r) == 8], [r for r in rows if len(r) == 6]
    assert [r[2] for r in coverage_rows] == ["2", "2", "2"]  # its one held-out scene and the new one, per set
    assert (held / "scenes.png").is_file()
    assert load_manifest(held / "data").splits == {"test": ["indoor_held_out_0000"]}
    assert {row[2] for row in rows} == {"training_condition", "sparsity_shift", "vio_shift"}  # the MuJoCo sets
    for row in rows:
        entry = metrics["test_sets"][row[2]]
        assert row[1] == "1"  # the tiny profile's train scenes
        if "irmse_reduction" in entry:
            assert row[3] == f"{change_text(entry)} ({len(entry['scenes'])})"
        for seed in metrics["seeds"]:
            frames = json.loads((held / "eval" / "demo0" / row[2] / f"seed{seed}" / "results.json").read_text())
            assert {f["name"].split("/")[1] for f in frames["frames"]} == {"indoor_held_out_0000"}
    other = tmp_path / "other"
    other.mkdir()
    stored = json.loads((out / "demo.json").read_text())
    stored["settings"]["data"]["fps"] = 15.0
    (other / "demo.json").write_text(json.dumps(stored))
    assert run_command(path.name, script.main, [str(tmp_path / "h2"), str(out), str(other)]) == 2
    message = capsys.readouterr().err.strip()
    assert len(message.splitlines()) == 1 and str(other) in message and not (tmp_path / "h2").exists()


def test_stand_in_draws_scores_every_seed_under_every_draw(tiny_run, tmp_path, capsys):
    """scripts/stand_in_draws.py: a seed under its own draw is the demo's own evaluation, read and not run again;
    every other (seed, draw) runs eval with only the stand-in's seed changed, on the same frames, and gives other GA
    depth; each draw's column is the per-scene change over those evaluations. Fewer than two draws is one message
    with status 2 and writes nothing."""
    out, path, script, metrics = _script_on(tiny_run, "stand_in_draws", capsys)
    draws = tmp_path / "draws"
    assert run_command(path.name, script.main, [str(draws), str(out), "--draws", "0", "3", "--workers", "1"]) == 0
    text = capsys.readouterr().out
    for key in ("training_condition", "sparsity_shift", "vio_shift"):
        table = text.split(f"\n{key} (")[1].split("\n\n")[1]
        frames = {}
        for draw in (0, 3):
            for seed in metrics["seeds"]:
                folder = draws / "eval" / f"draw{draw}" / key / f"seed{seed}"
                if draw == seed:  # the demo's own evaluation
                    assert not folder.exists()
                    folder = out / "eval" / key / f"seed{seed}"
                command = json.loads((folder / "done.json").read_text())["command"]
                assert f"--mono simulated:{draw}:" in command
                frames[draw, seed] = json.loads((folder / "results.json").read_text())["frames"]
        theirs = frames[0, 0]
        for (draw, seed), mine in frames.items():
            assert [f["name"] for f in mine] == [f["name"] for f in theirs]
            if draw != 0:
                scored = [(a, b) for a, b in zip(mine, theirs) if a["scored"] and b["scored"]]
                assert scored and any(a["ga_irmse"] != pytest.approx(b["ga_irmse"]) for a, b in scored)
        columns = {d: scene_changes([frames[d, s] for s in metrics["seeds"]]) for d in (0, 3)}
        for name in columns[0]:
            assert f"| {name} | {change_text(columns[0][name])} | {change_text(columns[3][name])} |" in table
    assert run_command(path.name, script.main, [str(tmp_path / "d2"), str(out), "--draws", "0"]) == 2
    message = capsys.readouterr().err.strip()
    assert len(message.splitlines()) == 1 and "--draws" in message and not (tmp_path / "d2").exists()


def test_demo_retrain_with_no_change_reproduces_the_demo_and_says_a_change(tiny_run, tmp_path, capsys):
    """scripts/demo_retrain.py: retrained with a setting the demo already has, on the demo's own cache, every seed's
    checkpoint scores as the demo's did on every pair (paired difference +0.0), so its training is the demo's; under
    --draws each pair is one evaluation of both checkpoint sets with that stand-in seed; a changed setting reaches
    the checkpoint; a seed of --seeds the demo did not train is trained and scored on the new side only; a key the
    train config lacks is one message with status 2 and writes nothing."""
    out, path, script, metrics = _script_on(tiny_run, "demo_retrain", capsys)
    same = tmp_path / "same"
    assert run_command(path.name, script.main, [str(same), str(out), "--set", "trainer.max_steps=2"]) == 0
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| ") and "_" in line]
    assert {row[0].strip("| ") for row in rows} == set(metrics["test_sets"]) - {"vio_shift_temporal_ga"}
    for row in rows:
        assert row[2] == row[3] and row[4].startswith("+0.0 ± 0.0 pt")
    (theirs,) = (out / "train_cache").glob("*.h5")  # the steps leave the cache as it was: the run's own, linked
    assert (same / "train_cache" / theirs.name).stat().st_ino == theirs.stat().st_ino
    drawn = tmp_path / "drawn"
    argv = [str(drawn), str(out), "--set", "data.mono_draws=2", "--draws", "3", "--workers", "1"]
    assert run_command(path.name, script.main, argv) == 0
    capsys.readouterr()
    assert not (drawn / "train_cache" / theirs.name).exists()  # more draws: a cache of its own
    for seed in metrics["seeds"]:
        (checkpoint,) = (drawn / "train" / f"seed{seed}" / "checkpoints").glob("*.ckpt")
        assert read_checkpoint(checkpoint)["hyper_parameters"]["data"]["mono_draws"] == 2
        for which in ("demo", "new"):
            done = json.loads(
                (drawn / "eval" / which / "sparsity_shift" / f"seed{seed}_draw3" / "done.json").read_text()
            )
            assert "--mono simulated:3:" in done["command"]
    other = tmp_path / "other"  # a seed the demo did not train: the retrained column only, the pairs unchanged
    first, new_seed = metrics["seeds"][0], max(metrics["seeds"]) + 5
    argv = [str(other), str(out), "--set", "trainer.max_steps=2", "--seeds", str(first), str(new_seed)]
    assert run_command(path.name, script.main, [*argv, "--draws", "0", "1"]) == 0
    printed = capsys.readouterr().out
    main_table, per_seed = printed.split("retrained, per seed and draw")
    rows = [line.split(" | ") for line in main_table.splitlines() if line.startswith("| ") and "_" in line]
    assert rows and all(row[4].startswith("+0.0 ") for row in rows)  # the pairs in common: seed 0 as the demo's
    for draw in (0, 1):
        assert (other / "eval" / "new" / "sparsity_shift" / f"seed{new_seed}_draw{draw}" / "done.json").is_file()
        assert not (other / "eval" / "demo" / "sparsity_shift" / f"seed{new_seed}_draw{draw}").exists()
    assert len(list((other / "train" / f"seed{new_seed}" / "checkpoints").glob("*.ckpt"))) == 1
    lines = [line for line in per_seed.splitlines() if line.startswith("| ") and not line.startswith("| test set")]
    cells = [[c.strip(" %") for c in line.strip("|").split("|")] for line in lines]
    assert {(c[0], int(c[1])) for c in cells} == {(row[0].strip("| "), s) for row in rows for s in (first, new_seed)}
    for c in cells:  # the mean over the seed's draws
        assert abs(float(c[4]) - (float(c[2]) + float(c[3])) / 2) <= 0.06
    bad = tmp_path / "bad"
    assert run_command(path.name, script.main, [str(bad), str(out), "--set", "data.nothing.here=1"]) == 2
    message = capsys.readouterr().err.strip()
    assert len(message.splitlines()) == 1 and "data.nothing" in message and not bad.exists()
