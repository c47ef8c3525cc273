"""Cross-code check: the spline and the FEM solvers run the same relaxations and the same modes.

Scene cases: a shipped scene (``vesicle_common/scene_files``) relaxed by
``spline_ref.relaxation.run`` and ``membrane_fem.relaxation.run`` (the scene's own resolution,
or ``spline_elements`` spans of the scene's degree and ``fem_elements`` Hermite elements), each
writing its trajectory to a temporary directory. Under local inextensibility the FEM runs with
the P2 tension and the slaved parametrisation ("P2+slaved", :func:`fem_settings`; the P2 tension
alone locks the node distribution, membrane_fem.relaxation), the stomatocytes with
"P2+slaved+convex" (a stiffer spacing functional in the slip). Levels: "quick"
the rates only; "default" the rates and :data:`DEFAULT_PAIRS` (pairs that meet the targets at
about a minute per solver); "full" also every shipped scene at its own resolution and
:data:`FULL_PAIRS`. A scene the FEM cannot run (ValueError, e.g. stokes without
membrane_fem's bulk fluid) is a skipped row and a failing claim, not a crash. Compared:

* relaxation time: |tau_fem / tau_spline - 1| (both the driver's energy decay time tau_E);
* final energy: |e_fem - e_spline| (reduced e = E / 8 pi kappa);
* shape distance: at every output time present in both runs, the symmetric Hausdorff distance
  between the two meridians in R0 units (the max over either curve of the distance to the other;
  for curves this close it is the largest normal distance). Each curve is rebuilt exactly from
  the stored state (FEM: Hermite DOFs on the stored nodes; spline: scipy BSpline on the stored
  knots) at 20001 parameter values, nearest points by a k-d tree refined to the adjacent chords
  (chord error < 1e-8 R0). Also reported with the area-weighted centroids aligned along z. The
  two statics may return an up-down asymmetric initial shape (pear) as mirror images: the FEM
  curve is then mirrored (z -> -z; the flow is symmetric under it) and "mirrored" says so;
* each run's energy identity per output interval dissipating more than 1e-6 e_0 (the driver's
  ``energy_identity_error_body``; target :data:`IDENTITY_TARGET`).

End-state cases ("linear"): for every shipped scene at constant volume, both solvers linearise
the scene's flow at the equilibrium it relaxes to (:func:`end_state`; the same number of
elements, :data:`LINEAR_ELEMENTS`) and compare the slowest shape mode's rate gamma_1 (target
1e-4, the tau target): tau_E = tau / (2 gamma_1) is the relaxation time of the exponential tail
every run of the scene ends in, whatever its stopping rule or any slow drift of its
parametrisation (``equilibrium_modes`` of spline_ref.dynamics and membrane_fem.dynamics).
Under local inextensibility the FEM linearises with the P2 tension on element pairs
(membrane_fem.dynamics.END_PRESSURE): the P2 tension of its runs locks at the stomatocyte's
neck (gamma_1 of stomatocyte-membrane 1.0575 at 64 elements, 1.0310 at 128, approaching the
spline's 1.02457 from above like h^2.3), and the shape modes are told from the stretching modes
the unlocked spaces admit by their local area change (:data:`LINEAR_STRETCH`). Measured
2026-12-22 (spline / FEM P2/2 differences in gamma_1): the prolate (pear scenes) 5.7e-7 (l2,
64) and 1e-6 to 8e-6 (membrane, stokes, both; 64 and 112); the stomatocyte 8.6e-7 (l2, 96),
under local inextensibility 2.9e-4, 3.0e-5, 3.3e-5, 8.7e-6 (membrane at 64, 96, 112, 128) and
1.4e-4, 2.1e-5 (membrane + stokes at 96, 112).

Targets (issue 7): tau to 1e-4 relative, e to 1e-8, distance below 1e-4 R0. Rate cases: the
linearised sphere rates l = 2..8 of both solvers at their default resolutions, max relative
difference (target 1e-6); the FEM rates of a dissipation its dynamics does not run are "not
built".
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

NAME = "crosscode"
TITLE = "Cross-code: spline and FEM solvers on the same relaxations and modes"

TARGETS = {"tau": 1e-4, "energy": 1e-8, "distance": 1e-4, "rates": 1e-6}
#: the energy identity per output interval (the driver's body intervals, BODY_FLOOR)
IDENTITY_TARGET = 1e-6
QUICK_SCENES = ()
#: default: (scene, spline spans, FEM elements), None = the scene's own resolution. oblate-l2
#: meets every target from 32/32 on (measured 2026-12-21 at load ~3, spline degree 5: tau_E,
#: e and shape differences 1.1e-4, 1.9e-8, 2.2e-6 R0 at 24/24 (misses tau and e); 1.4e-6,
#: 1.3e-9, 8.9e-7 at 32/32 (17 s spline, 53 s FEM); 2.3e-7, 3.9e-10, 9.9e-7 at 36/36;
#: 6.0e-9, 1.5e-11, 2.0e-7 at 48/48 (13 s, 81 s)). Pear-l2 at 24/24 misses by 4.5e-3, 4.3e-8,
#: 1.5e-4 R0 (meets them at 48/48); the rest is left to "full"
DEFAULT_PAIRS = (("oblate-l2", 32, 32),)
#: the scenes whose spline runs use the slaved parametrisation with the tension on every span
#: (spline_settings). Measured 2026-12-24, spline alone at 48 spans (regraded adaptive mesh with
#: the coarsened tension before): stomatocyte-membrane finished in 19 s (was 63 s and its slow
#: tail), tau_E 0.02554 s (was 0.362 s; FEM 48 0.02510 s), e 4.2e-8 above the reference (was
#: 3.2e-7); at 64 spans 54 s, tau_E 0.02455 s, e 2.8e-9 above; stomatocyte-stokes 67 s (was a
#: crawl, t = 0.497 s at a 1500 s cap), tau_E 0.05636 s (FEM 48: 0.05589 s), e 1.4e-7 above
#: at the energy_tol stop; stomatocyte-membrane-stokes 54 s (was a crawl), tau_E 0.08105 s,
#: e 5.6e-8 above. Pairs, spline slaved / FEM P2+slaved+convex unless named (runs alone,
#: compared offline with this module's distance): stomatocyte-membrane 64/64 (FEM P2/2+slaved+
#: convex, 894 s): shapes 5.0e-6 R0, tau_E 0.02455 / 0.02492 s (1.5e-2), e 3.8e-8 apart;
#: 96/64: shapes 4.6e-6 R0, tau 1.7e-2, e 4.0e-8 (spline 96: 580 s, tau_E 0.02451 s, e 9.3e-10
#: above the reference at its stop); stomatocyte-stokes 48/48 (FEM 759 s): shapes 2.5e-5 R0,
#: tau_E 0.05636 / 0.05589 s (8.4e-3), e 1.1e-7 apart. The shapes now meet 1e-4 R0; tau and e
#: miss on the FEM's side: its flows end 3.9e-8 (64, Aitken e_inf) and 2.5e-7 (stokes 48, at
#: the stop) above the reference, against its statics' 3.2e-9 (64) and 1.9e-8 (48), while the
#: spline's slaved flows end at their statics' e (64: e_inf 1.9e-9 above, statics 1.9e-9). The
#: likely cause is the FEM's flow mesh, adapted to the c0 = 0.2 start (its slip's spacing
#: functional holds that node distribution); not its spacing weight alone: its slip Hessian at
#: 48 elements has a near-null direction at every weight from 3 to 10 (smallest eigenvalue
#: -1.2e-4 to -7e-5). The fitted tau_E depends on the end state's e_inf at the window's low end
#: (1e-6 of the drop, 7e-9 here): the spline at 48 / 64 spans fits 0.02554 / 0.02455 s when
#: stopped at energy_tol 1e-8 and 0.02572 / 0.02456 s at 1e-12. The FEM at 64 (P2/2+slaved+
#: convex) at 1e-12 (2530 s, 3966 steps) creeps from 3.94e-8 to 3.74e-8 above the reference
#: between t = 0.45 and 2.2 s and fits 0.02556 s (0.02492 at 1e-8): a slow tail of its own.
#: Measured 2026-12-24: that end state is the FEM statics' minimiser on the flow's mesh (the
#: c0 = 0 statics by continuation on the c0 = 0.2 mesh: 3.75e-8 above the reference at 64
#: elements, 1.575e-7 at 48), and the creep was the slip's floored slope directions
#: (membrane_fem.relaxation.SLAVED_FLOOR, now 1e-12 with SLAVED_POLE_STIFFNESS). Since then
#: the FEM at 64 (energy_tol 1e-12) ends at that minimiser without a creep (1309 steps, 1079 s,
#: e_inf 3.749e-8 above the reference), fitted tau_E 0.024582 s: 7.9e-4 from the spline's 64
#: spans at the same energy_tol (0.024563 s; 96 spans 0.024509), shapes 4.0e-6 R0 apart, e
#: 3.6e-8 apart (the FEM's flow mesh).
#: stomatocyte-l2 since 2026-12-24 (the slaved L2 flow, vesicle_common.slip.SLAVED_L2_
#: TANGENTIAL): the spline's parametrisation drift is gone (fitted tau_E 4.857e-4 / 4.7460e-4 /
#: 4.7397e-4 / 4.7396e-4 s at 48 / 64 / 96 / 128 spans against 0.0209 s before; the end
#: state's 4.777e-4 s; e 3.3e-8 / 1.8e-9 / 5.6e-11 / 1.9e-11 above the reference; 26 / 53 /
#: 158 / 472 s). The FEM's slaved L2 flow at 48 elements crept at the end with the former
#: floor (e from 1.89e-7 at 6 ms to 1.60e-7 at 36 ms; fitted tau_E 3.65e-3 s, against 0.158 s
#: unslaved); with floor 1e-12 and the pole stiffness it ends at its flow-mesh minimiser
#: (1.575e-7 above, energy_tol 1e-12, 575 steps, 364 s), fitted tau_E 4.811e-4 s; at 64
#: elements 4.8090e-4 s (3.74e-8 above, 898 steps, 1343 s): the FEM's tau_E converges 1.5e-2
#: above the spline's. Its excess over e_inf is 1.1 % / 4 % above the spline's at 2 / 3 ms
#: (both solvers' 48 and 64 alike), and its slip does about 1e-4 of the dissipation (48: 9.9e-5,
#: 64: -1.6e-4; the spline's 128: 1.3e-8), of the order of the excess at the fit window's low
#: end: the FEM slip's shape work was the suspect. Shapes 48/48 3.5e-5 R0 (1.2e-5
#: aligned; unslaved 1.2e-4), e 1.2e-7 apart (the FEM's flow mesh). Checked 2026-12-24: the
#: mechanism was the slaving's pole stiffness kept in the flow's slip, which slowed the two pole
#: slope directions to 9.9 and 16 / tau (the shape mode's 10.47); with the flow's own 1e-8
#: (membrane_fem.relaxation.SLAVED_FLOW_POLE_STIFFNESS, FEM_FAST_POLES_SCENES) the FEM fits
#: 4.75113e-4 s at 64 elements (903 steps, 694 s; at 48 elements 4.8025e-4 with 1e-9 or 0),
#: 1.1e-3 from the spline's 64 spans and 2.4e-3 from its 128, its excess over e_inf within
#: 1.5e-4 / 6.8e-4 of the spline 128's at 2 / 3 ms (the spline's 64: 1.1e-4 / 4.4e-4).
#: With the FEM's exact Jacobian (membrane_fem.relaxation.FemModel.jacobian, 2026-12-24) the
#: 64 elements take 263 s (24171 f evaluations against 95110) for the same tau_E, and 96
#: elements finish (energy_tol 1e-12, 1894 steps, 1273 s beside another run): tau_E
#: 4.739609e-4 s, 4.5e-6 from the spline's 128 spans, e 7.8e-10 apart, shapes 9.9e-7 R0
#: (5.4e-7 aligned) apart over the run: every target met; its excess over e_inf within
#: 1.1e-4 of the spline 128's from 0.2 to 5 ms. The FEM at 128 elements does not confirm it:
#: its convex spacing weight is 1000 (100 at 96; SLAVED_CONVEX_SPACINGS), two slip directions
#: start at SLAVED_FLOOR, and it fits 4.8018e-4 s (1.3e-2 long) with shapes 1.6e-5 R0 off at
#: 1 ms (3703 steps, 4258 s)
#: stomatocyte-membrane-free since 2026-12-25 (the collapse rule's neck and the integrators'
#: compensated time let the slaved flow pass its pop): t* = 2.300178 / 2.301029 / 2.301065 /
#: 2.3010654 s at 48 / 64 / 96 / 128 spans, fitted tau_E (every 1 ms, energy_tol 1e-10)
#: - / 2.664369e-3 / 2.663113e-3 / 2.663097e-3 s, e 1 + 1.9e-10 at the stop (184 / 357 / 621 /
#: 1356 s); its ALE mesh crawls from t = 1.90 s
SLAVED_SPLINE_SCENES = ("stomatocyte-membrane", "stomatocyte-stokes",
                        "stomatocyte-membrane-stokes", "stomatocyte-l2",
                        "stomatocyte-membrane-free")
#: L2 scenes the FEM runs with its slaved L2 flow while the spline keeps the scene's own mesh.
#: stomatocyte-l2-free (measured 2026-12-24): on its material mesh the FEM (24 elements) passes
#: the retraction at 0.9 ms, but the invagination's nodes end bunched at a pole (element arc
#: lengths 0.003 to 0.48 R0) and the run crawls at t = 1.7 ms (15400 steps in 575 s); slaved it
#: ends at the sphere at 4 ms (e - 1 = 2.1e-8, 2878 steps, 581 s), fitted tau_E 2.037e-4 s
#: against the spline's 2.051e-4 s from its regraded 48-span start (773 s), shapes 4.6e-5 R0 at
#: t = 0, 6.4e-3 R0 in the retraction (0.9 ms), 2.0e-5 R0 centroid-aligned at 2.5 ms, e 4.4e-8
#: apart. The spline's slaved flow does not pass the retraction at 48 spans (step-size collapse
#: at 0.863 ms, spacing weight 1e-2 or 1), nor does the FEM's at 48 elements (0.893 ms, smallest
#: radius of curvature 0.019 R0 under an arc-length-equidistributing slip)
FEM_SLAVED_L2_SCENES = ("stomatocyte-l2-free",)
#: scenes whose FEM slip keeps only the small pole stiffness in the flow ("+fastpoles",
#: membrane_fem.relaxation.SLAVED_FLOW_POLE_STIFFNESS): with the slaving's the pole slope
#: directions relax at the L2 stomatocyte's shape rate and its fitted tau_E came out 1.5e-2
#: long. Not stomatocyte-l2-free: it collapses in the retraction with the small one (24
#: elements); not the membrane stomatocytes: the same tau_E, 1.65x the wall (64 elements)
#: stomatocyte-membrane-free since 2026-12-25: with the slaving's pole stiffness (1e-6 of K's
#: largest diagonal entry) the FEM's slip crept after the pop, W_slip ~ 1e-5 >> W, its rate
#: proportional to 1 / that stiffness (at the 64-element end state W_slip 6.2e-8 / 6.2e-7 / 6.0e-6
#: / 3.4e-4 with 1e-6 / 1e-7 / 1e-8 / 0), so e ended 1 + 2.2e-8 and tau_E had no fit (residual
#: 0.33); with "+fastpoles" it ends at 1 + 1.857e-10 (the spline 128's 1 + 1.861e-10) and fits
#: tau_E 2.664294e-3 / 2.663775e-3 s at 48 / 64 elements (4.5e-4 / 2.5e-4 from the spline's 128
#: spans), t* 2.3010265 / 2.3010438 s (1.7e-5 / 9.4e-6; without it 2.3011293 / 2.3010941 s,
#: from above); 1524 / 2692 s
FEM_FAST_POLES_SCENES = ("stomatocyte-l2", "stomatocyte-membrane-free")
#: scenes whose FEM slip keeps its Hessian along straight lines ("+straight", membrane_fem.
#: relaxation.SLAVED_STRAIGHT), the slip their records were measured with. stomatocyte-l2 at
#: 128 spans / 96 elements (measured 2026-12-25 through run_case): with the curved Hessian (the
#: spacing weight 1 where the straight one took 100) the FEM crawled near its end, steps 1e-5 s
#: at t = 8.6 ms when FULL_MAX_WALL stopped it (2302 steps; its shapes within 1.9e-7 R0 of the
#: spline's until then, e 9e-10 above the spline's end), where the straight one finishes in
#: 1273 s with every target met; which of the two (the Hessian or the weight) slows it is not
#: separated. With "+straight" the pair meets every target again (re-measured 2026-12-25 after
#: the change, run_case 128/96: tau 4.8e-6, e 7.9e-10, shapes 9.9e-7 R0, 5.4e-7 aligned; 88 /
#: 1122 s). With Radau's full-Newton fallback (2026-12-25) both finish: the straight one in
#: 227 s (tau 4.9e-6, e 7.9e-10, shapes 9.9e-7 R0), the curved one in 491 s under heavier load
#: (tau 5.1e-6, e 7.9e-10, shapes 1.9e-7 R0); its crawl was the simplified Newton's, not the
#: Hessian's. The straight one stays, the faster of the two as measured.
#: stomatocyte-l2-free: its retraction was measured with the straight one only
FEM_STRAIGHT_SCENES = ("stomatocyte-l2", "stomatocyte-l2-free")
#: full: these pairs too (besides every shipped scene at its own resolution), each solver's
#: run with the wall limit set to FULL_MAX_WALL s. The stomatocytes since the spline's regraded
#: start (spline_ref.relaxation.curvature_graded; measured 2026-12-22 at load ~3, spline / FEM
#: wall): stomatocyte-l2 48/48 shape distance 1.2e-4 R0 (2.7e-5 aligned), e 4.0e-8 apart, the
#: fitted tau_E 6.5 apart (both measure the parametrisation drift; the scene's header), 29 s /
#: 354 s; stomatocyte-membrane 48/48 shape distance 6.3e-5 R0, e 1.6e-7 apart, tau_E 0.93
#: apart, 63 s / 602 s. At 64/64 stomatocyte-l2's shapes agree to 7.7e-6 R0 over the first
#: 2 ms and to 2.1e-5 aligned over the run, but the raw distance grows to 1.9e-4 after 3 ms as
#: the two parametrisation drifts move the shape along the axis differently (60 s / 1045 s).
#: Why the stomatocyte-membrane tau_E and e miss (measured 2026-12-22): the spline's run ends
#: in a slow tail, not in the shape mode's decay. Its excess energy over the reference
#: equilibrium falls with the shape mode to 2.5e-6 (48 spans) / 1.2e-6 (64) at t = 0.25 s and
#: then e-folds in about 0.4 s instead of tau_E = 0.024 s, so the energy_tol stop ends it
#: 3.2e-7 / 2.2e-7 above (its statics: 5.7e-8 / 1.9e-9 above) with fitted tau_E 0.36 / 0.16 s.
#: The tail e-folds at the rates of the stretching modes of its coarsened tension (the
#: end-state table's "slower stretching": 12 modes from 0.018 / tau at 64 spans, 22 from
#: 0.0096 / tau at 112; normal shares below 0.1), and its amplitude depends on the ALE mesh's
#: redistribution (48 spans, MESH_RELAXATION 0.1 / 1 / 10: e - e_ref at t = 0.25 s 6.2e-6 /
#: 2.5e-6 / 1.5e-6, at the end 1.0e-6 / 3.2e-7 / 2.0e-7, 114 / 64 / 174 s): which of the two
#: feeds it is not separated. The FEM's runs at 48 (P2+slaved,
#: whose P2 admits no stretching mode; P2/2+slaved, 595 s) fit tau_E 0.02515 / 0.02510 s, 3 %
#: above the end state's 0.02440 s, and end 1.6e-7 above the reference e (P2/2: shapes 5.7e-5
#: R0 from the spline's 48). Since 2026-12-24 the spline runs the stomatocytes under local
#: inextensibility with its slaved slip, which has no tail (SLAVED_SPLINE_SCENES, above).
#: stomatocyte-l2 at 128 spans / 96 elements (run_case, the scene's energy_tol 1e-10, measured
#: 2026-12-24 beside another run, 1445 s for the pair): tau 4.5e-6, e 7.9e-10, shapes 9.9e-7 R0
#: (5.4e-7 aligned): every target met (SLAVED_SPLINE_SCENES, above, for the 1e-12 runs and
#: why the FEM at 128 elements does not: its convergence past 96 is not shown)
#: The stomatocytes under local inextensibility, each solver alone (2026-12-25, the spline with its
#: model Jacobian; energy_tol 1e-12 for membrane, the scenes' 1e-8 for the others; fitted tau_E in
#: s): the spline converges, stomatocyte-membrane 0.02456256 / 0.02450831 / 0.02450759 at 64 / 96 /
#: 128 spans (74 s at 128), stomatocyte-stokes 0.05569679 / 0.05566996 / 0.05566961 (592 s at 128),
#: stomatocyte-membrane-stokes 0.0810509 (48) / 0.0789971 / 0.0789315 / 0.0789306 (64 / 96 / 128,
#: 339 s at 128); its energy's decay rate per output interval tends to the end state's 2 gamma_1
#: (2.049 / tau). The FEM (P2/2+slaved+convex) fits 0.02458198 / 0.02457597 at 64 / 96 elements
#: (2.8e-3 above the spline's 128, 96's run stopped at t = 0.67 s) and stokes 0.05543726 at 64
#: (4.2e-3 below, through run_case with 64 spans: e 4.8e-8, shapes 1.8e-4 R0) and
#: membrane-stokes 0.07901662 at 64 (1.1e-3 above the spline's 128; through run_case with 64
#: spans, 234 / 896 s: tau 2.5e-4, e 3.6e-8, shapes 3.7e-6 R0). Why the membrane one
#: misses: the FEM's slaved flow does not come to rest. At its end state (64 elements, spacing
#: weight 10) W = 1.894e-8 = -W_slip: the physical flow and the slip circulate (V = -s), so E is not
#: stationary there and e - e_inf keeps a term linear in the shape mode, which decays at gamma_1
#: instead of 2 gamma_1: the FEM's per-interval rate falls from 2.04 at e - e_inf ~ 1e-7 to 1.6 (64)
#: and 1.0 (96, weight 100) below 1e-10, and the fit window's last points (excess 7e-9) sit 2.5 %
#: high. The spline's slip (weight 0.01) ends with W = 6e-12. The linearisation at the FEM's end
#: state has no mode slower than the shape mode (gamma 1.025, then 2.99 / tau), and the fast pole
#: stiffness ("+fastpoles") leaves the tail as it is (64 elements: rates 2.030 / 2.000 / 1.931 at
#: 0.35 / 0.40 / 0.45 s against 2.030 / 2.000 / 1.925 without), and the spacing weight 1 in place of
#: the convex one does not run (64 elements: steps 3e-6 tau at t = 1.1 tau; its Hessian is
#: indefinite at the start, and at the end state too below weight 10: smallest eigenvalues -0.16,
#: -5.7e-2, -6e-6 at 0.01, 0.1, 1).
#: That diagnosis of the tau miss was wrong (measured 2026-12-25, with the slip's Hessian along
#: the constrained reparametrisations, membrane_fem.relaxation.SlavedSlip._curvature, which is
#: definite at weight 1 where the straight-line one needed 10): at 64 elements P2/2+slaved+convex
#: (weight 1) still circulates at its end (W = 1.72e-8 = -W_slip) and fits tau_E 0.0245796 s,
#: while P2+slaved+convex, whose P2 tension leaves no weakly divergence-free motion, comes to
#: rest (W 8e-13, W_slip 5e-12 at t = 0.65 s) and fits 0.0245814 s (662 steps, 328 s); both end
#: at e = 1.98383425100, 3.7e-8 above the spline's 128 spans. Neither the circulation nor the
#: spacing weight sets the FEM's tau_E; at 64 elements it is 7.7e-4 from the spline's 64 spans
#: (0.0245626 s), about as far as the spline's 64 is from its own 128 (2.2e-3), and its energy
#: excess over its end value at 0.25 s sits 0.24 % above the spline 128's, as the spline 64's
#: does (0.23 %): the FEM at 64 is under-resolved like the spline at 64. Its convergence was not
#: measured: at 96 elements the P2 flow is stiff (the physical flow's Jacobian has eigenvalues
#: to -1.6e9 / tau against -2.3e8 at 64, about h^-4.7; its model Jacobian is exact to 3e-8 and
#: the simplified Newton contracts by 4e-3 at h = 1e-2 tau) and its steps stayed at 8e-4 tau
#: (2348 steps to t = 3.2 tau in 1842 s; stopped). Through run_case at 64/64 with the curved
#: slip (P2+slaved+convex, tau / e / shapes, spline / FEM wall): stomatocyte-stokes 1.6e-4 /
#: 3.5e-8 / 2.3e-6 R0, 110 / 1566 s (with P2/2 and the straight-line slip: 4.7e-3 / 4.8e-8 /
#: 1.8e-4); stomatocyte-membrane-stokes 2.8e-4 / 3.5e-8 / 2.4e-6 R0, 147 / 866 s (P2/2: 2.5e-4 /
#: 3.6e-8 / 3.7e-6); identities per body interval 1.2e-9 to 2.8e-9. The FEM's fitted tau_E
#: 0.0557057 / 0.0790194 s are 6.5e-4 / 1.1e-3 from the spline's 128 spans; all three FEM
#: stomatocytes end 3.5e-8 to 3.7e-8 above the spline's converged e, the FEM statics' error on
#: the flow's mesh (adapted to the c0 = 0.2 start) at 64 elements.
#: The pears at 48/48 through run_case (measured 2026-12-25 at load ~3-4, tau / e / shapes,
#: spline / FEM wall): pear-membrane 1.0e-6 / 6.3e-10 / 3.0e-6 R0, 36 / 155 s;
#: pear-membrane-free 1.4e-6 / 2.1e-12 / 4.3e-6, 29 / 246 s; pear-stokes 1.4e-6 / 3.9e-9 /
#: 4.1e-6, 199 / 631 s; pear-membrane-stokes 1.4e-6 / 3.9e-9 / 4.1e-6, 178 / 660 s;
#: pear-l2-free 4.3e-7 / 1.8e-10 / 1.1e-6, 26 / 35 s: every target met, identities per body
#: interval 5.6e-10 to 1.2e-8. oblate-membrane 1.4e-5 / 2.5e-11 but shapes 8.6e-4 R0 at t = 0
#: (the FEM's initial slaving moves the singular start: 7.4e-4 R0 with the centroids aligned,
#: 6.0e-5 at 2.5 ms, 2e-8 at the end) and 1.2e-4 R0 from 5 ms on, a rigid axial shift of one
#: curve (aligned: 1e-6 at 20 ms); 51 / 740 s. The shift is the FEM's: its slaved start is no
#: longer up-down symmetric (z from -0.37691 to 0.37662 R0, the spline's +-0.37613) and its
#: centroid sits at -1.2e-4 R0 (the spline's at 4e-15); the slip keeps int z dS to first order
#: in each of the initial slaving's Newton steps only, and the flow keeps it from there.
#: Since 2026-12-25 the FEM slip's Hessian is taken along the constrained reparametrisations
#: (membrane_fem.relaxation.SlavedSlip._curvature; the straight-line one had O(force) negative
#: directions, so its initial slaving of the singular start did not converge in 30 steps and
#: moved the shape) and the slaving restores the centroid after each step. Through run_case at
#: 48/48 (tau / e / shapes, FEM wall): oblate-membrane 4.4e-6 / 2.7e-11 / 7.3e-7 R0 (at t = 0),
#: 372 s (was 740 s): every target met, identity per body interval 2.5e-9 (FEM); its initial
#: slaving converges in 6 Newton steps and keeps z within +-0.3761213 R0. pear-membrane 9.4e-7 /
#: 6.3e-10 / 3.0e-6 R0, 104 s (was 155 s); pear-membrane-free 1.4e-6 / 2.2e-12 / 4.3e-6 R0, 171 s
#: (was 246 s); pear-stokes 1.3e-6 / 3.9e-9 / 4.1e-6 R0, 296 s (was 631 s);
#: pear-membrane-stokes 1.3e-6 / 3.9e-9 / 4.1e-6 R0, 317 s (was 660 s); FEM identities 8.9e-10,
#: 4.6e-10, 3.1e-9 and 2.9e-9.
#: The FEM at 96 elements (measured 2026-12-25): its steps were held at 1e-3 - 3e-3 tau
#: (5e-5 - 1.5e-4 s) not by the stiffness nor the Jacobian's accuracy but by the simplified
#: Newton iteration, whose one
#: Jacobian misses how the neck's stiffness moves across a step; with Radau's full-Newton
#: fallback (vesicle_common.integrators.Radau, FemModel.full_newton) stomatocyte-membrane runs
#: in 296 s (214 steps, 149 of them with the stage Jacobians) and the three stomatocytes meet
#: every target at 128 spans / 96 elements, through run_case (P2+slaved+convex; tau / e /
#: shapes max (aligned), spline / FEM wall, the two beside each other): stomatocyte-membrane
#: 5.3e-5 / 7.9e-10 / 1.3e-7 (1.2e-7) R0, 50 / 282 s; stomatocyte-stokes 5.5e-7 / 7.9e-10 /
#: 3.1e-7 (2.7e-7), 394 / 627 s; stomatocyte-membrane-stokes 4.5e-6 / 7.9e-10 / 1.7e-7
#: (1.3e-7), 222 / 581 s; identities per body interval 1.8e-9 to 8.5e-9. The FEM's fitted
#: stomatocyte-membrane tau_E converges 0.0248318 / 0.0245813 / 0.0245100 s at 48 / 64 / 96
#: elements (1.3e-2 / 3.0e-3 / 9.8e-5 from the spline's 128 spans); its 3.5e-8 energy offset
#: at 64 was resolution (7.9e-10 at 96). But not monotonically: at 128 elements (FEM alone,
#: energy_tol 1e-12, 812 s) it fits 0.0245343 s (1.1e-3 long) and ends 1.7e-9 above the
#: spline's e (96: 7.9e-10); with "+fastpoles" (the flow's pole stiffness 1e-8) it ends at the
#: same e but fits 0.0245112 s (1.5e-4 long; 588 s, identity 9.6e-10 against 8.7e-9), though
#: the two excesses over their own ends differ by 0.86 % at most in the fit window (at its last
#: point, t = 0.35 s, excess 7e-9; 6e-11 of e): that much of the tail moves tau_E by 9.4e-4.
#: Without it its excess energy follows
#: the spline 128's to 1e-4 until t = 0.2 s and then decays more slowly (ratio 1.0099 at
#: 0.35 s, 96 elements 1.0009), and its slip's dissipation W_slip falls only 0.55x per 0.05 s
#: at the end (1.6e-10 -> 1.4e-11; 96: 3.7e-11 -> 2.0e-12; the physical W 7.7x): a slow
#: parametrisation mode feeds the fit window's tail, 4x stronger at 128 than at 96, so the
#: 96-element agreement is not yet a converged one.
FULL_PAIRS = (("pear-l2", 48, 48), ("oblate-l2", 48, 48), ("pear-l2-free", 48, 48),
              ("oblate-membrane", 48, 48), ("pear-membrane", 48, 48),
              ("pear-membrane-free", 48, 48), ("pear-stokes", 48, 48),
              ("pear-membrane-stokes", 48, 48), ("stomatocyte-l2", 48, 48),
              ("stomatocyte-l2", 128, 96),
              ("stomatocyte-membrane", 48, 48), ("stomatocyte-stokes", 48, 48),
              ("stomatocyte-membrane-stokes", 48, 48), ("stomatocyte-membrane", 128, 96),
              ("stomatocyte-stokes", 128, 96), ("stomatocyte-membrane-stokes", 128, 96),
              ("stomatocyte-l2-free", 48, 24), ("stomatocyte-membrane-free", 128, 64))
#: pairs whose runs get more wall than FULL_MAX_WALL: stomatocyte-membrane-free at 128 / 64 took
#: 1356 / 2692 s (measured 2026-12-25 with three runs on the two cores), most of the FEM's in
#: its pop (about 1000 steps with the stage Jacobians). Measured offline with this module's
#: distance (spline slaved / FEM P2+slaved+convex+fastpoles): tau 2.5e-4 and shapes 2.9e-2 R0
#: miss, e 4.1e-13 meets; pop times 2.3010654 / 2.3010438 s (9.4e-6 apart); the shapes agree
#: to 1e-4 R0 but within ~20 ms of the pop, where they move at ~130 R0/s and more, so that the
#: distance target there asks the pop times to agree to ~1e-7 s
FULL_PAIR_WALL = {("stomatocyte-membrane-free", 128, 64): 5400.0}
#: the wall limit of every "full" scene run, in place of the scene's own. It bounds the cost of
#: ``--full``: it was 7200 s, and stomatocyte-membrane-free at its own resolution, which crawled
#: in both solvers (since 2026-12-25 its slaved pair finishes, FULL_PAIR_WALL; the spline's ALE
#: run at 24 spans still crawls) (spline
#: at 24 spans: from t = 1.90 s steps of 1e-6 to 5e-6 s with two rejections per accepted step;
#: FEM at 24: steps 4e-4 s, 834 of 1058 rejected near t = 2.18 s), would have spent two hours
#: per solver to show the same failure. The longest finished run it cuts short: none measured
#: (FEM 48-element stomatocytes 873 to 1593 s are not among the full pairs). A run stopped by it
#: is a row with status "failed: max_wall" and the time it reached, not a silent omission.
FULL_MAX_WALL = 1800.0
RATE_CASES = (("l2",), ("membrane",), ("l2", "membrane"), ("stokes",), ("membrane", "stokes"))
TENSIONS = (0.0, 2.0)
SAMPLES = 20001


def _shipped():
    from vesicle_common.scenes import shipped

    return shipped()


def fem_settings(name: str) -> dict:
    """The FEM's mesh motion and tension space for a shipped scene. Under local inextensibility
    (membrane viscosity or bulk fluid): the material mesh with the P2 tension and the slaved
    parametrisation ("P2+slaved", membrane_fem.relaxation: the P2 tension alone locks the node
    distribution and stalls the flow, the coarse P2/2 leaves a slow spurious tail). Measured at
    24/24 (spline spans / FEM elements): pear-membrane-free tau 1.04e-4, e 5.5e-9, shapes
    5.7e-5 R0 (ALE P2/2: tau 48 % off); oblate-membrane tau 5.9e-5, e 6.1e-11, shapes 4.3e-3
    R0 at t = 0 (its singular start: the initial slaving moves the shape) and 8.1e-5 from
    7.5e-3 s on; pear-membrane at 48 elements tau 4.0e-6 from the spline's 48 spans;
    pear-membrane-stokes at 24 elements 8.9e-6 in tau and 2.0e-8 in e from the spline's 48
    spans (the spline's own 24 is 4.5e-3 off), at 48 elements 1.2e-6 and 3.9e-9.

    The stomatocytes return the material mesh with "P2+slaved+convex" (since 2026-12-22; the
    ALE mesh with P2/2 they had failed with NaN: stomatocyte-stokes at t = 0.23 s after 2257 s
    of wall, stomatocyte-membrane at 0.27 s). Measured with it (the slip's spacing weight raised to 10, where its Hessian is
    positive definite: at weight 1 the quenched stomatocyte's initial slaving ran away, W 0.25
    -> 1.0e3), which finishes where the ALE failed; 2026-12-22 through run_case at 24/24
    (revision d49a714, load 3-8), FEM / spline:
    stomatocyte-membrane finishes at t = 0.45 s in 88 s, e 4.3e-6 above the spline's (FEM
    1.98383939; the FEM statics' own c0 = 0 minimiser 1.98383505 at 24, 1.98383423 at 48: the
    flow keeps the initial mesh, adapted to the c0 = 0.2 neck), identity per body interval
    2.4e-8 with the slip's share (0.27 without), shapes 4.6e-5 R0 at t = 0 and 2.5e-2 R0 at
    0.1 s: the spline at 24 spans is the unconverged one (e at 0.05 / 0.1 s: spline 24
    1.98620 / 1.98492, spline 48 1.98502 / 1.98403, FEM 24 1.98499 / 1.98401, FEM 48 1.98500 at
    0.05); the spline at 48 spans crawls (steps 1e-5 s, 636 of 1363 rejected at t = 0.11 s;
    from the statics' grading: from the regraded start it finishes, 337 steps in 57 s);
    stomatocyte-stokes 200 s, fitted tau_E 0.0432 s against 0.0498 s (13 % off), e 4.5e-6,
    shapes 3.2e-3 R0 (t = 0.05 s), 3.2e-4 at the end, identity 1.5e-8 (8.4e-2 without);
    stomatocyte-membrane-stokes 203 s, tau_E 0.0545 against 0.0789 s (31 %), e 4.4e-6, shapes
    1.5e-2 R0, identity 6.5e-9; stomatocyte-membrane-free not finished (stopped by hand at
    t = 2.18 s, 1272 s of wall, inside the snap-through: e 1.98383 -> 1.95070, steps 4e-4 s,
    834 of 1058 rejected; identity 1.7e-8). At 24 elements the driver calls each finished
    FEM stomatocyte "stalled" (residual ratio 4.9e-2 - 5.1e-2 > STALL_RATIO; the FEM statics'
    own minimiser at 24 has 2.4e-2, at 48 1.8e-3), so run_case has no FEM tau_E there (the
    fitted ones above are the summary's relaxation_fit). None meets the 1e-4 / 1e-8 / 1e-4 R0
    targets at 24. At 48 elements (FEM runs alone, compared offline with crosscode's distance):
    stomatocyte-membrane finishes (residual ratio 8.1e-3) at t = 0.40 s in 873 s, tau_E
    0.02515 s, e 1.98383437 (1.4e-7 above its statics), identity 4.5e-6 (8.7e-3 without);
    stomatocyte-stokes finishes (5.3e-3) at 0.57 s in 1593 s, tau_E 0.05589 s (the spline's 24
    spans: 0.04977, 12 % off; the FEM's 24: 0.0432), e 1.98383446 (2.6e-7 below the spline's
    24), shapes 3.8e-3 R0 from the spline's 24 (t = 0.01 s), identity 1.7e-7. The spline at 48
    spans crawls on both (stokes: t = 0.0157 s after 320 s, steps 3e-5 s, 117 of 190 rejected;
    regraded, it reaches t = 0.497 s at a 1500 s cap, steps 2e-6 s near equilibrium;
    its e(0.01 s) 1.98712543 against the FEM's 1.98712306 at 48, 1.98712417 at 24 and the
    spline's 24 1.98736870). An L2 scene the spline runs slaved (:data:`SLAVED_SPLINE_SCENES`:
    stomatocyte-l2), or one in :data:`FEM_SLAVED_L2_SCENES` (stomatocyte-l2-free), runs the
    slaved L2 flow ("+slaved+convex"), those in :data:`FEM_FAST_POLES_SCENES` with the flow's
    small pole stiffness ("+slaved+convex+fastpoles"), those in :data:`FEM_STRAIGHT_SCENES` with
    the slip's former Hessian ("+straight"). A stomatocyte under local inextensibility in
    :data:`FEM_FAST_POLES_SCENES` (stomatocyte-membrane-free) runs "P2+slaved+convex+fastpoles".
    Otherwise the scene's own (material mesh)."""
    from vesicle_common.scenes import load

    d = load(name).physics.dissipation
    if tuple(d) == ("l2",) and (name in SLAVED_SPLINE_SCENES or name in FEM_SLAVED_L2_SCENES):
        # the slaved L2 flow (no tension space), as the spline runs it (or, FEM_SLAVED_L2_
        # SCENES, where the FEM's material mesh collapses and the spline's does not)
        fast = "+fastpoles" if name in FEM_FAST_POLES_SCENES else ""
        straight = "+straight" if name in FEM_STRAIGHT_SCENES else ""
        return {"fem_mesh": "material", "fem_pressure": "+slaved+convex" + fast + straight}
    if "membrane" in d or "stokes" in d:
        if name.startswith("stomatocyte"):
            fast = "+fastpoles" if name in FEM_FAST_POLES_SCENES else ""
            return {"fem_mesh": "material", "fem_pressure": "P2+slaved+convex" + fast}
        return {"fem_mesh": "material", "fem_pressure": "P2+slaved"}
    return {"fem_mesh": None, "fem_pressure": None}


def spline_settings(name: str) -> dict:
    """The spline's mesh motion for a shipped scene: the stomatocytes under local
    inextensibility run with the slaved parametrisation and the tension on every span, and
    stomatocyte-l2 with the slaved L2 flow (``spline_ref.relaxation.SplineModel(slip=True)``,
    in place of the scene's mesh motion), which have no slow tail (:data:`SLAVED_SPLINE_SCENES`);
    the rest keep the scene's own mesh."""
    return {"spline_slip": name in SLAVED_SPLINE_SCENES}


def _scene(name, spline_elements=None, fem_elements=None, max_wall=None):
    return {"kind": "scene", "scene": name, "spline_elements": spline_elements,
            "fem_elements": fem_elements, "max_wall": max_wall, **fem_settings(name),
            **spline_settings(name)}


def cases(level: str) -> list[dict]:
    out = []
    tensions = TENSIONS[:1] if level == "quick" else TENSIONS
    for d in RATE_CASES:
        for s in tensions:
            out.append({"kind": "rates", "dissipation": list(d), "tension": s})
    if level == "quick":
        return out + [_scene(n) for n in QUICK_SCENES]
    shipped = set(_shipped())
    out += [{"kind": "linear", "scene": name, "elements": n} for name in sorted(shipped)
            if end_state(name) is not None for n in LINEAR_ELEMENTS[level]]
    if level == "full":
        out += [_scene(n, max_wall=FULL_MAX_WALL) for n in sorted(shipped)]
        out += [_scene(n, sp, fe, FULL_PAIR_WALL.get((n, sp, fe), FULL_MAX_WALL))
                for n, sp, fe in FULL_PAIRS if n in shipped]
    else:
        out += [_scene(n, sp, fe) for n, sp, fe in DEFAULT_PAIRS if n in shipped]
    return out


# ------------------------------------------------------------------------------ curves
def fem_curve(nodes, y, u):
    """(r, z) of a FEM state y (free DOFs) on the mesh ``nodes`` at parameters u."""
    from membrane_fem.geometry import HermiteCurve

    curve = HermiteCurve(np.asarray(nodes))
    return curve.sample(curve.full(np.asarray(y)), u)


def spline_curve(knots, degree, P, u):
    """(r, z) of spline control points P (2n,) on ``knots`` at parameters u."""
    from scipy.interpolate import BSpline

    P = np.asarray(P)
    n = P.size // 2
    return (BSpline(knots, P[:n], int(degree))(u), BSpline(knots, P[n:], int(degree))(u))


def _to_polyline(points, other):
    """Distance of each point (k, 2) to the polyline ``other`` (m, 2)."""
    from scipy.spatial import cKDTree

    _, i = cKDTree(other).query(points)
    best = np.full(points.shape[0], np.inf)
    for j0 in (i - 1, i):
        j0 = np.clip(j0, 0, other.shape[0] - 2)
        a, b = other[j0], other[j0 + 1]
        ab = b - a
        t = np.clip(np.sum((points - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1),
                                                                     1e-300), 0.0, 1.0)
        d = np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
        best = np.minimum(best, d)
    return best


def _centroid_z(c):
    r, z = c[:, 0], c[:, 1]
    ds = np.hypot(np.diff(r), np.diff(z))
    rm, zm = 0.5 * (r[1:] + r[:-1]), 0.5 * (z[1:] + z[:-1])
    return float(np.sum(zm * rm * ds) / np.sum(rm * ds))


def curve_distance(a, b) -> float:
    """Symmetric Hausdorff distance of two densely sampled curves (k, 2), (m, 2)."""
    return float(max(_to_polyline(a, b).max(), _to_polyline(b, a).max()))


# ------------------------------------------------------------------------------ cases
def _rates_case(case):
    from membrane_fem.dynamics import modes as fem_modes
    from spline_ref.dynamics import modes as spline_modes

    d, s = tuple(case["dissipation"]), case["tension"]
    t0 = time.perf_counter()
    sp = spline_modes(d, s, 8)
    t1 = time.perf_counter()
    out = {**case, "spline": {"rates": sp["rates"], "elements": sp["elements"],
                              "degree": sp["degree"],
                              "error_vs_reference": max(sp["relative_error"].values())}}
    seconds = {"spline": t1 - t0}
    try:
        fm = fem_modes(d, s, 8)
    except ValueError as exc:  # a dissipation membrane_fem does not run (stokes before it had one)
        out["fem"] = None
        out["difference"] = None
        out["note"] = f"not built in membrane_fem: {exc}"
    else:
        seconds["fem"] = time.perf_counter() - t1
        out["fem"] = {"rates": fm["rates"], "elements": fm["elements"],
                      "error_vs_reference": max(fm["relative_error"].values())}
        out["difference"] = max(abs(fm["rates"][l] / sp["rates"][l] - 1.0) for l in fm["rates"])
    out["seconds"] = seconds
    return out


# ------------------------------------------------------------------------------ end states
#: shape modes of the linearised flow at a scene's end state: normal share at least this and
#: rate above LINEAR_FLOOR (1/tau). Measured (2026-12-22, both solvers, 24 to 128 elements):
#: the shape modes at the stomatocyte have shares 0.39 (stokes), 0.41 (membrane), 1.00 (l2), at
#: the prolate 0.54 to 1.00; the spurious tangential modes (the spline's pressure space, the
#: FEM's L2 at 24 elements) at most 0.26 with rates below 3e-3 / tau, the rigid translation
#: (stokes: no translation constraint) a rate of 1e-10 / tau and below
LINEAR_SHARE = 0.3
LINEAR_FLOOR = 1e-3
#: under local inextensibility, also a relative local area change (the solvers' ``stretch``,
#: ||div_s v|| / ||v||) below this (1/R0): the tension spaces that do not lock (the spline's
#: coarsened one, the FEM's P2/2) test the inextensibility against fewer functions than the
#: velocity has tangential DOFs, which leaves weakly divergence-free stretching modes. Measured
#: (2026-12-22, stomatocyte-membrane at 64 elements): the slow shape modes 1.1e-1 (spline),
#: 3.5e-2 (FEM P2/2), 7.9e-4 (FEM P2); the stretching modes 19 (spline, share 0.24) and 74 to
#: 182 (FEM P2/2: from 0.68 / tau, one with share 0.32, which the share alone lets through);
#: at 48 elements 0.14 / 0.07 against 16 and above; at 32 the two kinds mix (the spline's shape
#: mode 1.04, the FEM's 0.42 beside a mode of share 0.41 and stretch 5.6): the filter needs 48
#: elements at the stomatocyte. At the prolate (112): shape modes below 1e-4 (spline) and 0.41
#: (FEM P2/2, stokes alone, whose bulk damping resists stretching weakly)
LINEAR_STRETCH = 1.0
#: resolutions (spline spans of the scene's degree = FEM Hermite elements) of the end-state
#: cases; quick: none. The FEM's rates at the stomatocyte scatter by about 1e-4 from 64 to 128
#: elements (the FEM's END_PRESSURE comment), the spline's converge monotonically (membrane
#: 1.024995, 1.024591, 1.024577, 1.024574 at 64, 96, 112, 128 spans); 112 is the coarsest of
#: these at which every scene meets the target (measured differences at 96: up to 1.4e-4)
LINEAR_ELEMENTS = {"default": (112,), "full": (64, 96, 112, 128)}
#: the quenched pear (c0 3 -> 0 at v = 0.8) relaxes to the prolate (the runs' final_branch)
END_BRANCH = {"pear": "prolate"}


def end_state(name: str):
    """(reduced_volume, c0, branch) of the equilibrium a shipped scene relaxes to, or None: a
    quench at constant volume of an equilibrium shape ends at the equilibrium of the same
    reduced volume and the quenched c0 (the pear: on the prolate branch). Scenes with a free
    volume end at the sphere, whose rates the "rates" cases compare."""
    from vesicle_common.scenes import load

    sc = load(name)
    if not sc.physics.constrain_volume or sc.initial.shape != "equilibrium":
        return None
    b = sc.initial.branch
    return float(sc.initial.reduced_volume), float(sc.physics.c0), END_BRANCH.get(b, b)


def _shape_modes(gam, share, stretch, local, count=4):
    """The slowest ``count`` shape modes: (rates, shares, stretches) sorted, filtered by
    LINEAR_SHARE, LINEAR_FLOOR and, with ``local`` inextensibility, LINEAR_STRETCH."""
    order = [i for i in np.argsort(gam) if share[i] >= LINEAR_SHARE and gam[i] > LINEAR_FLOOR
             and (not local or stretch[i] < LINEAR_STRETCH)]
    pick = order[:count]
    return ([float(gam[i]) for i in pick], [float(share[i]) for i in pick],
            [float(stretch[i]) for i in pick])


def _linear_case(case):
    """Both solvers' slowest shape modes at the scene's end state (module doc; each solver's
    ``dynamics.equilibrium_modes``; the FEM's tension space ``case["fem_pressure"]``, default
    its END_PRESSURE)."""
    from membrane_fem.dynamics import END_PRESSURE, Flow
    from membrane_fem.dynamics import equilibrium_modes as fem_modes
    from membrane_fem.relaxation import reduced_viscosities
    from spline_ref.dynamics import equilibrium_modes as spline_modes
    from vesicle_common.scenes import load

    sc = load(case["scene"])
    state = end_state(case["scene"])
    d, n = tuple(sc.physics.dissipation), int(case["elements"])
    local = Flow(dissipation=d).local_area
    pressure = case.get("fem_pressure") or END_PRESSURE
    visc = reduced_viscosities(sc)
    unit = sc.viscous_time()
    out = {**case, "end_state": {"reduced_volume": state[0], "c0": state[1], "branch": state[2]},
           "dissipation": list(d), "time_unit_s": unit, "seconds": {}}
    for side in ("spline", "fem"):
        t0 = time.perf_counter()
        if side == "spline":
            res, gam, share, st = spline_modes(state, d, n, sc.discretization.degree, visc)
        else:
            res, gam, share, st = fem_modes(state, d, n, visc, pressure=pressure)
        rates, shares, stretches = _shape_modes(gam, share, st, local)
        out["seconds"][side] = time.perf_counter() - t0
        # the stretching modes relaxing more slowly than the slowest shape mode: a run that
        # excites them ends in their tail instead of the shape mode's
        slow = np.sort(gam[(st >= LINEAR_STRETCH) & (gam > 0)
                           & (gam < (rates[0] if rates else np.inf))]) if local else []
        out[side] = {"energy": float(res.energy), "rates": rates, "shares": shares,
                     "stretches": stretches, "slow_stretching": len(slow),
                     "slowest_stretching": float(slow[0]) if len(slow) else None,
                     "tau_E_s": 0.5 * unit / rates[0] if rates else None,
                     "elements": n, "degree": sc.discretization.degree if side == "spline" else 3}
    out["fem"]["pressure_space"] = pressure if local else None
    gs, gf = out["spline"]["rates"], out["fem"]["rates"]
    out["difference"] = abs(gf[0] / gs[0] - 1.0) if gs and gf else None
    out["difference_second"] = abs(gf[1] / gs[1] - 1.0) if len(gs) > 1 and len(gf) > 1 else None
    return out


def _stretching(side) -> str:
    """The end-state table's entry for the slow stretching modes of one solver."""
    k = side.get("slow_stretching")
    if k is None:
        return "-"
    return "0" if not k else f"{k} (from {side['slowest_stretching']:.3g})"


def _summary_keys(s):
    keys = ("status", "relaxation_time", "final_energy", "energy_identity_error",
            "energy_identity_error_body", "energy_identity_error_cumulative", "area_error",
            "volume_error", "steps", "rejected", "elements", "degree", "mesh", "final_branch",
            "t_end_s", "message", "pressure_space", "stationarity_residual_ratio")
    return {k: s.get(k) for k in keys}


def _snap(a, b) -> dict:
    """The time of each run's fast event (snap-through), where its smallest step is below the
    driver's COLLAPSE_STEP viscous times (stomatocyte-membrane-free's dimple pops with steps of
    2e-16 - 3e-13 s against 5e-8 s), and their relative difference; empty where neither snaps.
    Across a snap the shapes at matched times differ by the event's speed times the difference
    of the times, so its time is the comparison that tells the two flows apart there."""
    from vesicle_common.driver import COLLAPSE_STEP

    snaps = {}
    for side, d in (("spline", a), ("fem", b)):
        h, t = d["step_sizes_s"], d["step_times_s"]
        if not (h.size and d["times_reduced"][-1] > 0):
            continue
        tau = d["times_s"][-1] / d["times_reduced"][-1]  # the run's viscous time [s]
        if h.min() < COLLAPSE_STEP * tau:
            snaps[side] = float(t[np.argmin(h)])
    if not snaps:
        return {}
    out = {"snap_times_s": snaps}
    if len(snaps) == 2:
        out["snap_difference"] = abs(snaps["fem"] / snaps["spline"] - 1.0)
    return out


def _scene_case(case):
    import dataclasses

    from membrane_fem.relaxation import run as fem_run
    from spline_ref.relaxation import run as spline_run
    from vesicle_common.scenes import load

    name = case["scene"]
    sc = load(name)
    if case.get("max_wall"):
        sc = dataclasses.replace(sc, integrator=dataclasses.replace(
            sc.integrator, max_wall=float(case["max_wall"])))
    sc_spline = sc
    if case.get("spline_elements"):
        sc_spline = dataclasses.replace(sc_spline, discretization=dataclasses.replace(
            sc_spline.discretization, elements=case["spline_elements"]))
    sc_fem, note = sc, None
    if case.get("fem_mesh") and case["fem_mesh"] != sc.discretization.mesh:
        sc_fem = dataclasses.replace(sc, discretization=dataclasses.replace(
            sc.discretization, mesh=case["fem_mesh"]))
        note = (f"scene mesh {sc.discretization.mesh!r}: the FEM ran with mesh "
                f"{case['fem_mesh']!r}")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        try:  # the FEM first: a scene it cannot run (stokes) is then skipped at once
            fs = fem_run(sc_fem, out=Path(tmp) / "fem", quiet=True,
                         elements=case["fem_elements"], pressure=case.get("fem_pressure"))
        except ValueError as exc:  # e.g. stokes while membrane_fem has no bulk fluid
            fs = {"status": f"not run: {exc}"}
        t1 = time.perf_counter()
        if fs["status"].startswith("not run"):
            return {**case, "spline": _summary_keys({"status": "not run (FEM skipped)"}),
                    "fem": _summary_keys(fs), "skipped": fs["status"],
                    "seconds": {"spline": 0.0, "fem": t1 - t0},
                    "tau_difference": None, "energy_difference": None, "max_distance": None}
        ss = spline_run(sc_spline, out=Path(tmp) / "spline", quiet=True,
                        slip=bool(case.get("spline_slip")))
        t2 = time.perf_counter()
        out = {**case, "spline": _summary_keys(ss), "fem": _summary_keys(fs),
               "seconds": {"spline": t2 - t1, "fem": t1 - t0}}
        if note:
            out["note"] = note
        ps, pf = Path(tmp) / "spline" / "trajectory.npz", Path(tmp) / "fem" / "trajectory.npz"
        if not (ps.exists() and pf.exists()):
            out["note"] = "a run wrote no trajectory"
            out["tau_difference"] = out["energy_difference"] = out["max_distance"] = None
            return out
        a, b = np.load(ps), np.load(pf)
        ts, tf = a["times_s"], b["times_s"]
        u = np.linspace(0.0, 1.0, SAMPLES)
        times, dist, dist_aligned = [], [], []
        # the two statics may return mirror images of an up-down asymmetric shape (z -> -z):
        # the FEM curve is mirrored if that matches the initial spline curve better
        c0s = np.array(spline_curve(a["knots"], a["degree"], a["state"][0], u)).T
        c0f = np.array(fem_curve(b["nodes"], b["state"][0], u)).T
        flip = np.array([1.0, -1.0])
        mirror = curve_distance(c0s, c0f * flip) < curve_distance(c0s, c0f)
        out["mirrored"] = bool(mirror)
        for i, t in enumerate(ts):
            j = np.flatnonzero(np.isclose(tf, t, rtol=1e-9, atol=0.0))
            if not j.size:
                continue
            cs = np.array(spline_curve(a["knots"], a["degree"], a["state"][i], u)).T
            cf = np.array(fem_curve(b["nodes"], b["state"][j[0]], u)).T
            if mirror:
                cf = cf * flip
            times.append(float(t))
            dist.append(curve_distance(cs, cf))
            shift = _centroid_z(cs) - _centroid_z(cf)
            dist_aligned.append(curve_distance(cs, cf + np.array([0.0, shift])))
        out.update(_snap(a, b))
    out["times_s"] = times
    out["distance"] = dist
    out["distance_aligned"] = dist_aligned
    out["max_distance"] = max(dist) if dist else None
    out["max_distance_aligned"] = max(dist_aligned) if dist_aligned else None
    ts_, tf_ = ss.get("relaxation_time"), fs.get("relaxation_time")
    out["tau_difference"] = abs(tf_ / ts_ - 1.0) if ts_ and tf_ else None
    out["energy_difference"] = abs(fs["final_energy"] - ss["final_energy"]) \
        if fs.get("final_energy") is not None and ss.get("final_energy") is not None else None
    return out


def run_case(case: dict) -> dict:
    if case["kind"] == "rates":
        return _rates_case(case)
    if case["kind"] == "linear":
        return _linear_case(case)
    return _scene_case(case)


# ------------------------------------------------------------------------------ summary
def _fmt(x, f="{:.3e}"):
    return "-" if x is None else f.format(x)


def _failed(summ) -> bool:
    return str(summ.get("status", "")).startswith("failed")


def _status(summ) -> str:
    """A run's status, with the time it reached when it failed (e.g. at its wall limit)."""
    st = str(summ.get("status"))
    t = summ.get("t_end_s")
    return f"{st} at t = {t:.4g} s" if _failed(summ) and t is not None else st


def _label(r) -> str:
    """scene@spline spans/fem elements[/tension][/mesh] of a scene result."""
    s, f = r["spline"], r["fem"]
    return (f"{r['scene']}@{s.get('elements')}/{f.get('elements')}"
            + (f"/{f['pressure_space']}" if f.get("pressure_space") else "")
            + (f"/{f['mesh']}" if f.get("mesh") else ""))


def summarise(results: list[dict], out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from verification.studies import split_failed

    out = Path(out)
    results, failed = split_failed(results)  # a case that raised: a FAIL claim naming it
    rates = [r for r in results if r["kind"] == "rates"]
    scenes = [r for r in results if r["kind"] == "scene"]
    tables, claims, figures = [], list(failed), []
    rows = []
    for r in rates:
        rows.append(["+".join(r["dissipation"]), r["tension"],
                     f"{r['spline']['elements']}/p{r['spline']['degree']}",
                     _fmt(r["spline"]["error_vs_reference"]),
                     "-" if r["fem"] is None else r["fem"]["elements"],
                     "-" if r["fem"] is None else _fmt(r["fem"]["error_vs_reference"]),
                     _fmt(r["difference"]) if r["difference"] is not None else "not built"])
        if r["difference"] is not None:
            claims.append({"claim": f"FEM and spline rates l = 2..8 agree ({'+'.join(r['dissipation'])}, "
                                    f"sigma = {r['tension']:g})",
                           "measured": r["difference"], "tolerance": TARGETS["rates"],
                           "pass": bool(r["difference"] < TARGETS["rates"])})
    tables.append({"caption": "Linearised sphere rates l = 2..8: max relative error against the "
                              "quasi-spherical theory and max relative FEM-spline difference",
                   "columns": ["dissipation", "sigma", "spline el/deg", "spline vs theory",
                               "fem elements", "fem vs theory", "fem vs spline"],
                   "rows": rows})
    linear = sorted((r for r in results if r["kind"] == "linear"),
                    key=lambda r: (r["scene"], r["elements"]))
    # each scene's finest end-state case (sorted by elements: the last one wins); its spline
    # tau_E, the tail every run of the scene ends in, stands beside the trajectories' fitted ones
    finest = {r["scene"]: r for r in linear}
    end_tau = {name: r["spline"].get("tau_E_s") for name, r in finest.items()}
    rows = []
    for r in scenes:
        s, f = r["spline"], r["fem"]
        fem_res = (f"{f['elements']}" + (f" {f['pressure_space']}" if f.get("pressure_space")
                                          else "") + (f" {f['mesh']}" if f.get("mesh") else "")
                   if f.get("elements") is not None else "-")
        rows.append([r["scene"],
                     f"{s['elements']}/p{s['degree']}"
                     + (" slaved" if "slaved" in str(s.get("mesh")) else "")
                     if s.get("elements") is not None else "-", fem_res,
                     _status(s), _status(f), _fmt(s["relaxation_time"]),
                     _fmt(f["relaxation_time"]), _fmt(r.get("tau_difference")),
                     _fmt(end_tau.get(r["scene"])),
                     _fmt(s["final_energy"], "{:.10f}"), _fmt(f["final_energy"], "{:.10f}"),
                     _fmt(r.get("energy_difference")),
                     _fmt(r["distance"][0] if r.get("distance") else None),
                     _fmt(r.get("max_distance")),
                     _fmt(r.get("max_distance_aligned")),
                     _fmt(s.get("energy_identity_error_body")),
                     _fmt(f.get("energy_identity_error_body")),
                     _fmt(r["seconds"]["spline"], "{:.1f}"), _fmt(r["seconds"]["fem"], "{:.1f}")])
        label_res = f"spline {s.get('elements')}/p{s.get('degree')}, fem {fem_res}"
        if r.get("skipped"):
            claims.append({"claim": f"{r['scene']}: both solvers run the scene",
                           "measured": r["skipped"], "tolerance": None, "pass": False})
            continue
        for key, target, label in (("tau_difference", "tau", "relaxation time (relative)"),
                                   ("energy_difference", "energy", "final energy e"),
                                   ("max_distance", "distance", "shape distance / R0")):
            val = r.get(key)
            # a failed run (wall limit, collapse) stopped early: its last e, tau and shape are
            # not the relaxation's, so the comparison is shown but cannot pass
            stopped = [f"{side} {_status(summ)}" for side, summ in (("spline", s), ("fem", f))
                       if _failed(summ)]
            measured = (val if val is not None else "not available "
                        f"(spline {_status(s)}, fem {_status(f)})")
            if stopped and val is not None:
                measured = f"{val:.3e}, not a result: {'; '.join(stopped)}"
            claims.append({"claim": f"{r['scene']} ({label_res}): {label} agrees",
                           "measured": measured, "tolerance": TARGETS[target],
                           "pass": bool(val is not None and val < TARGETS[target]
                                        and not stopped)})
        for side, summ in (("spline", s), ("fem", f)):
            body = summ.get("energy_identity_error_body")
            claims.append({"claim": f"{r['scene']} ({side}, {label_res}): energy identity per "
                                    f"output interval dissipating > 1e-6 e_0",
                           "measured": body if body is not None else
                           f"not available ({summ['status']})",
                           "tolerance": IDENTITY_TARGET,
                           "pass": bool(body is not None and body < IDENTITY_TARGET)})
    if linear:
        lrows = []
        for r in linear:
            sp, fe = r["spline"], r["fem"]
            st = r["end_state"]
            lrows.append([r["scene"], f"{st['branch']} v={st['reduced_volume']:g}",
                          "+".join(r["dissipation"]), r["elements"],
                          fe.get("pressure_space") or "-",
                          _fmt(sp["rates"][0] if sp["rates"] else None, "{:.7g}"),
                          _fmt(fe["rates"][0] if fe["rates"] else None, "{:.7g}"),
                          _fmt(r["difference"]),
                          _fmt(sp["rates"][1] if len(sp["rates"]) > 1 else None, "{:.7g}"),
                          _fmt(r.get("difference_second")),
                          _fmt(sp["tau_E_s"], "{:.6g}"), _fmt(fe["tau_E_s"], "{:.6g}"),
                          _stretching(sp), _stretching(fe),
                          _fmt(r["seconds"]["spline"], "{:.1f}"),
                          _fmt(r["seconds"]["fem"], "{:.1f}")])
        for name, r in finest.items():
            claims.append({"claim": f"{name} (end state, {r['elements']} elements): the slowest "
                                    f"shape mode's rate agrees (asymptotic relaxation time)",
                           "measured": r["difference"] if r["difference"] is not None
                           else "no shape mode found",
                           "tolerance": TARGETS["tau"],
                           "pass": bool(r["difference"] is not None
                                        and r["difference"] < TARGETS["tau"])})
        tables.append({"caption": "Asymptotic relaxation at each constant-volume scene's end "
                                  "state (the equilibrium it relaxes to): the slowest shape "
                                  "modes of the linearised flow, gamma in 1/tau (the scene's "
                                  "time unit; amplitude rate), both solvers at the same number "
                                  "of elements (spline spans of the scene's degree, FEM cubic "
                                  "Hermite; under local inextensibility the FEM's tension "
                                  "space is given), their relative difference, and "
                                  "tau_E = tau / (2 gamma_1) [s], the time the excess energy's "
                                  "exponential tail approaches; the stretching modes "
                                  "(local area change >= LINEAR_STRETCH) slower than the "
                                  "slowest shape mode, count and slowest rate [1/tau], which a "
                                  "run that excites them ends in instead; wall times [s]",
                       "columns": ["scene", "end state", "dissipation", "elements",
                                   "fem tension", "spline gamma_1", "fem gamma_1",
                                   "|dgamma_1|/gamma_1",
                                   "spline gamma_2", "|dgamma_2|/gamma_2", "spline tau_E [s]",
                                   "fem tau_E [s]", "spline slower stretching",
                                   "fem slower stretching", "spline s", "fem s"],
                       "rows": lrows})
    tables.append({"caption": "Shipped scenes, both solvers: resolutions (spline spans/degree; "
                              "FEM Hermite elements, tension space, mesh motion), status, "
                              "energy relaxation time tau_E [s] (fitted to each run; the "
                              "end-state tau_E of the scene, spline, from the end-state table, "
                              "where there is one), final e, differences, largest "
                              "shape distance at matched output times [R0] (raw and with "
                              "centroids aligned), energy identity per output interval "
                              "(intervals dissipating > 1e-6 e_0), wall times [s]",
                   "columns": ["scene", "spline el/deg", "fem el", "spline status", "fem status",
                               "spline tau_E", "fem tau_E", "|dtau|/tau", "end-state tau_E",
                               "spline e", "fem e",
                               "|de|", "distance t=0", "max distance", "max distance (aligned)",
                               "spline identity", "fem identity", "spline s", "fem s"],
                   "rows": rows})
    snaps = [r for r in scenes if r.get("snap_times_s")]
    if snaps:
        tables.append({"caption": "Fast events: the time of each run's smallest step where it "
                                  "is below 1e-6 viscous times (a snap-through; stomatocyte-"
                                  "membrane-free's dimple popping) and the relative difference; "
                                  "across it the shapes at matched times differ by the event's "
                                  "speed times this difference",
                       "columns": ["pair", "spline t* [s]", "fem t* [s]", "|dt*|/t*"],
                       "rows": [[_label(r), _fmt(r["snap_times_s"].get("spline"), "{:.7f}"),
                                 _fmt(r["snap_times_s"].get("fem"), "{:.7f}"),
                                 _fmt(r.get("snap_difference"))] for r in snaps]})
    data = {_label(r): {"times_s": r.get("times_s", []), "distance": r.get("distance", [])}
            for r in scenes if any(d > 0 for d in r.get("distance") or [])}
    if data:  # no scene pair with distances (the quick level: rates only): no figure
        (out / "crosscode_distance.json").write_text(json.dumps(data, indent=1))
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for key, d in data.items():
            t, dd = np.array(d["times_s"]), np.array(d["distance"])
            ok = dd > 0
            ax.semilogy(t[ok], dd[ok], ".-", ms=3, label=f"{key} (max {dd.max():.1e})")
        ax.axhline(TARGETS["distance"], color="r", ls="--", label="target 1e-4 R0")
        ax.set(xlabel="t [s]", ylabel="shape distance spline-FEM [R0]",
               title="Largest distance between the two meridians at matched output times")
        ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(out / "crosscode_distance.png", dpi=100)
        plt.close(fig)
        figures.append({"file": "crosscode_distance.png", "data": "crosscode_distance.json",
                        "caption": "Symmetric Hausdorff distance between the spline and FEM "
                                   "meridians at matched output times (R0 units)"})
    md_linear = ("" if not linear else
                 " The end-state table linearises each constant-volume scene's flow at the "
                 "equilibrium it relaxes to (both solvers' statics, Hessians, damping and "
                 "constraints; shape modes are eigenvectors with a normal share of at least "
                 f"{LINEAR_SHARE:g}, a rate above {LINEAR_FLOOR:g} / tau and, under local "
                 f"inextensibility, a relative local area change below {LINEAR_STRETCH:g} / R0; "
                 "the FEM with the P2 tension on element pairs, as the P2 tension of its runs "
                 "locks at the stomatocyte's neck): its slowest rate "
                 "sets the relaxation time of the exponential tail, independently of where a "
                 "run stops and of any slow drift of a run's parametrisation, which the fitted "
                 "tau_E of the trajectories measures instead when it dominates the fit window "
                 "(stomatocyte-l2: the scene file).")
    md = ("FEM: cubic Hermite elements (the scene's degree is the spline's and is ignored). "
          "Under local inextensibility the FEM runs with the P2 tension (the exact divergence "
          "space of the C1 cubic velocity: no spurious tangential modes) and a fast slip of its "
          "parametrisation toward the discrete energy's minimum over reparametrisations "
          "(\"P2+slaved\", membrane_fem.relaxation): the P2 tension alone locks the node "
          "distribution and the membrane flows stall above the discrete minimiser; the coarse "
          "P2/2 finishes but keeps slowly relaxing spurious tangential modes (pear-membrane-free "
          "at 24/24: tau_E 48 % off with P2/2, 1.0e-4 with P2+slaved). The slip's share of dE/dt "
          "is integrated by the driver as a second quadrature and counted in the FEM's identity. "
          "The stomatocytes run with \"P2+slaved+convex\" (the slip's spacing weight raised "
          "until its Hessian is positive definite at the start; the ALE mesh with P2/2 failed "
          "with NaN on them); at 24/24 none meets the targets, the spline's 24 spans being the "
          "unconverged side; stomatocyte-l2's fitted tau_E measures the slow drift of the "
          "parametrisation after the shape has relaxed (its scene file). oblate-membrane starts "
          "singular (the "
          "dimple cap slides along the axis at no membrane dissipation) and the cap pops out "
          "within 3e-5 s; the driver's collapse rule asks the geometry (no neck or radius of "
          "curvature below 0.1 R0) and both solvers go through. The default pair, oblate-l2 at "
          "32/32, meets every target; the other pairs that do need 48 elements and are "
          "compared at --full. Differences at a scene's own resolution are each solver's "
          "discretisation error and the energy_tol stopping rule (e is still ~1e-8 above its "
          "limit when a run stops)." + md_linear)
    return {"figures": figures, "tables": tables, "claims": claims, "markdown": md}
