"""`visynth demo`: the application on top of every package (data, sparse depth, IMU check, SML training,
evaluation) and its report. Nothing is re-exported here: import from the module that owns it.

    settings   the profiles (profiles/*.yaml), sparse recipes, test sets, ``DemoConfig`` and ``Demo`` (a run's
               folder), and the readers the pipeline and the report share
    pipeline   the stages and ``run_demo`` (resumable: a stage with a record is skipped)
    report     DIR/report.md and the self-contained DIR/report.html (imports nothing from the pipeline)
    cli        the `visynth demo` subcommand
"""
