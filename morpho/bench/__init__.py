"""morpho benchmarks: run time against error (`accuracy`), speed (`speed`) and numerical
stability (`stability`), fitness against the converged reference (`fitness`) and paper
experiment 3 end to end (`experiment`), behind `morpho bench`; and the measurements behind
particular figures of the docs, one program each, run as `python -m morpho.bench.NAME --help`
(benchmarks/README.md says what each measures). Results are CSV files and PNG plots, by default
in benchmarks/results/ (run from the repository's root)."""
