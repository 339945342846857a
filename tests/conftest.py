import os

import pytest

# Offscreen MuJoCo on Mesa's EGL (no GPU needed); must be set before mujoco is imported anywhere.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# One OpenMP thread per test process, its idle threads asleep, before torch is imported anywhere: the suite runs
# two xdist workers on two cores, and torch's default (a thread per core in each worker, spinning while idle)
# oversubscribes them (base.threads says why). Subprocesses (the commands under test) inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# The `slow` tests: the render- and training-heavy ones, which `bash scripts/test.sh --fast` (pytest -m "not slow")
# leaves out and the whole suite (.ci/run) runs. Kept in this one list, by file or by test (every parametrisation),
# so that a test file's own edits never collide with it; tests/test_contract.py checks that each entry exists.
SLOW_FILES = {
    "test_dataset_build.py",  # whole builds, Ray, a kill and resume
    "test_demo.py",  # the demo's every stage on its tiny profile
    "test_eval_studies.py",  # studies train and evaluate end to end
    "test_generate_renderers.py",  # Blender against MuJoCo
    "test_kill_resume.py",
    "test_render_blender.py",
    "test_onnx.py",  # exports the SML and MiDaS-small networks and runs them on ONNX Runtime
    "test_training_infer.py",  # the SML network on sequences and images, and the command's processes
    "test_training_mono_train.py",  # MiDaS-small training runs
    "test_training_sml.py",  # builds (and trains, loads, folds) the 21 M-parameter SML network test by test
    "test_training_trainer.py",  # SML training runs, two-process DDP
    "test_vio.py",  # its fixture renders 120 frames and runs the VIO
}
# The rest: the longest of the fast loop's first measurement (each > 30 s wall on the loaded machine, ~9x its CPU).
SLOW_TESTS = {
    "test_eval_run.py::test_bench_pipeline_reports_every_stage",
    "test_eval_run.py::test_ga_only_and_paper_rows_beside_ours",
    "test_eval_run.py::test_nyu_eval_table_and_figure",
    "test_eval_run.py::test_void_eval_table_figure_and_metrics",
    "test_export_clients.py::test_export_refuses_bad_stamps_and_splits",
    "test_export_clients.py::test_void_export_of_a_dataset_build_follows_its_splits",  # builds a dataset
    "test_export_clients.py::test_void_export_as_kbnet_sets_it_up",
    "test_generate.py::test_scene_command_draws_a_map",
    "test_imu_sequence.py::test_bad_imu_input",
    "test_imu_sequence.py::test_export_refusals_leave_nothing_behind",
    "test_sparse_sequence.py::test_bad_sparse_input",
    "test_sparse_sequence.py::test_report_on_an_existing_set_and_a_clash",
    "test_sparse_sequence.py::test_sparsify_command_report_and_no_texture_frame",
    "test_worlds.py::test_trackers_on_a_furnished_room_reach_void_and_vins_counts",
    "test_generate.py::test_deterministic_and_resumes_after_sigkill",
    "test_generate.py::test_osmesa_gives_the_same_depth_as_egl",
    "test_generate.py::test_cameras_keep_looking_at_geometry",
    "test_render_mujoco.py::test_a_process_that_renders_can_then_load_torchvision",
    "test_training_scaffold.py::test_fast_paths_equal_griddata_on_random_inputs",
    # the second measurement (issue 24, -n 2 at load average 7): the network-running tests left in the fast loop
    "test_training_mono.py::test_midas_small_loads_strictly_and_predicts",
    "test_training_mono.py::test_midas_small_network_matches_manual_preprocessing",
    "test_training_robust.py::test_the_checkpoint_records_the_sources_and_options_and_eval_says_them",  # trains
    "test_training_robust.py::test_each_sample_draws_a_source_by_weight_and_robust_refits_ga",
    # the third (quiet machine, 70.6 s for the fast loop): its longest, 1.8-4 s each; the geometry tests stay
    "test_scenes.py::test_families_round_trip_and_are_seeded",
    "test_imu_cli.py::test_allan_prints_fitted_densities_and_writes_plot",
    "test_export_ros2.py::test_ros2_export_refuses_bad_input",
    "test_eval_run.py::test_python_m_eval_cli_exits_2_without_traceback",
    "test_worlds.py::test_furniture_order_is_drawn_and_pictures_hang_above_low_furniture",
    "test_worlds.py::test_textures_have_detail_at_the_scale_a_corner_detector_sees",
    "test_imu_sequence.py::test_imu_files_and_resynthesis",
    "test_view.py::test_view_every_nth_frame_and_bad_input",
    # spawn worker processes that import torch (about 5 s each)
    "test_parallel.py::test_results_come_back_in_job_order_at_one_thread_in_workers",
    "test_parallel.py::test_a_failing_job_raises_its_own_message",
    # the fourth (issue 24, 166 s at load 4.5 with the set-up stamp): the longest left, 2.5-6 s each, none geometry
    "test_eval_figures.py::test_pipeline_figure_has_the_paper_layout_and_centred_error_colours",
    "test_sparse_sparsify.py::test_report_pictures",
    "test_sparse_spec.py::test_sim_does_not_import_the_vio_which_registers_its_own_source",  # a new interpreter
    "test_bad_input.py::test_the_real_command_exits_2_in_one_line",  # a new interpreter; in-process cases stay
    "test_contract.py::test_sparse_depth_imports_gtsam_only_to_triangulate",  # a new interpreter
    "test_base_checks.py::test_bench_scripts_end_bad_input_in_one_message_and_status_2",  # one per bench script
    "test_dataset_config.py::test_presets_shrink_for_tests",
    "test_view.py::test_view_writes_a_recording_rerun_reads_back",
    "test_user_assets.py::test_assets_are_placed_where_asked_and_clear",
    "test_imu_cli.py::test_allan_reports_gaps",
    "test_export_tartanair.py::test_tartanair_export_refuses_what_is_not_a_sequence",
    "test_contract.py::test_evaluation_reads_checkpoints_without_importing_lightning",  # a new interpreter, the SML
}


def pytest_ignore_collect(collection_path, config):
    # The fast loop would import a slow file's module (and build its parametrisations) only to deselect every test
    # of it: each xdist worker collects on its own, so leaving them uncollected saves that twice.
    if collection_path.name in SLOW_FILES and config.getoption("markexpr", "") == "not slow":
        return True
    return None


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_FILES or f"{item.path.name}::{item.originalname}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
