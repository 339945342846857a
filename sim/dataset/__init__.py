"""Whole datasets: many scenes and sequences, scene-disjoint splits, a manifest, local or Ray execution.

    from visynth.sim.dataset.config import load_config, preset_path
    from visynth.sim.dataset.build import build
    from visynth.sim.dataset.verify import verify_dataset

    config = load_config("my-dataset.yaml")          # or load_config(preset_path("tartanair-style"))
    summary = build(config, "data/pretrain", workers=4, executor="local")
    report = verify_dataset("data/pretrain")

Modules: ``config`` (the YAML schema), ``build`` (plan and run), ``executors`` (process pool, Ray),
``manifest`` (manifest.json and checksum lists), ``verify``, ``info``, ``cli`` (``visynth dataset ...``).
This file imports nothing, so ``import sim.dataset.cli`` (at every ``visynth`` start) stays cheap.
"""
