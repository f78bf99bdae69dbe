"""morpho benchmarks: run time against error (`accuracy`), speed (`speed`) and numerical
stability (`stability`), behind `morpho bench`. Results are CSV files and PNG plots."""
