"""What both solvers share and neither owns: the scene files and their schema
(:mod:`vesicle_common.scenes`), the time integrators (:mod:`vesicle_common.integrators`) and the
relaxation driver (:mod:`vesicle_common.driver`: the time loop, stopping, analysis and output
around a solver's model of the flow). Nothing here knows about B-splines or Hermite elements."""
