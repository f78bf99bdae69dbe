"""The applications built on the pipeline: each one a program over the stages below it
(morphology, scene, engines, trial, fitness, evaluation, evolution, reports, pictures), and
none of them imported by a stage. `evolve_run` and `explore_run`: a run in its folder;
`explore/`: MAP-Elites; `reproduce`: the paper's experiments over seeds; `study`: a declared
grid of readings; `compare`: run folders side by side; `watch`: the live page of a run;
`soda`: sodaconstructor models in and out.
"""
