# Bayesian integration (§2.2) with the quadratic model (§3.1), no heuristics: the paper's Fig. 7.
grid:
  resolution_m: 0.1  # cell size Δ; the paper used 0.1 m (§6)
  extent: fit  # fit: grow to cover every beam in the logs; fixed: origin_m, size_m
  origin_m: [0.0, 0.0]  # fixed extent: world x, y of the lower-left corner
  size_m: [20.0, 20.0]  # fixed extent: width, height
  margin_m: 0.5  # fit extent: border of unknown cells around the beams
  max_cells: 100000000  # refuse grids whose box (width x height) is larger, a guard against wild poses; memory grows with the tiles observed
sensors:
  count: 20  # number of transducers in the ring (§6: 20)
  first_angle_deg: 0.0  # direction of transducer 0, CCW from the robot's +x (REP 103)
  spacing_deg: 18.0  # angle from transducer k to k+1, CCW (§6: 18); negative if clockwise
  radius_m: 0.2  # transducer distance from the robot centre (not given in the paper)
  beam_width_deg: 30.0  # ω, full width of the main lobe (§3; §6: about 30)
  min_range_m: 0.2  # shortest measurable range (§6: 0.20 m)
  max_range_m: 7.0  # longest measurable range; readings >= it mean no echo (§6: 7.0 m)
  max_error_m: 0.1  # ε, maximum range error (§3; not given in the paper)
  firing: interlaced  # groups readings without a scan column into scans (§6)
  no_echo: ignore  # no-echo readings: ignore, or clear the beam to max range (see README)
  no_echo_weight: 0.5  # clear: scale of a no-echo reading's emptiness
beam:
  model: quadratic  # quadratic (§3.1), exponential or exponential_simplified (§3.2)
safety_circle:
  enabled: false  # replace E_r by e^(-δ/M), M the half-scan's minimum range (§4)
  window_s: 1.0  # the current scan: each transducer's latest reading at most this old
  confine: true  # end emptiness at the circle, δ <= min(R, M) - ε (beyond the paper)
  bound: surfaces  # circle: M the half-scan's nearest echo (§4); surfaces: the nearest smooth plane of the scan that could mirror the beam (beyond the paper)
  critical_angle_deg: 10.0  # surfaces: γ, no larger than the smallest critical angle of smooth surfaces
  known_surfaces: false  # fuse twice: an echo whose arc lies on a cell the first pass labels occupied keeps its emptiness up to the nearest occupied cell of its lobe, beyond M, never past R (beyond the paper)
doorway:
  exemption: false  # no safety circle for readings recognised as doorways (§5)
  clear_opening: false  # fuse twice: echoes whose arcs cross a recognised doorway's opening put no occupancy (beyond the paper)
  max_angle_deg: 29.0  # max_angle: |α - 90°| and |β - α| below it (§5; learned, see README)
  max_dist_m: 0.16  # max_dist: |d| below it (§5; learned, see README)
  min_depth_m: 0.5  # d3 must reach this far beyond the wall (not in the paper)
  min_sightings: 2  # a doorway needs this many recognitions (not in the paper)
integrator:
  method: bayes  # bayes (§2.2) or addition (§2.1)
  max_confidence: 0.95  # c: one reading asserts P(R|Oc) in [1-c, c] (bayes), r_E, r_O <= c (addition)
decay:
  kind: none  # none; constant: multiply by factor; distance: by f(d)
  factor: 0.99  # constant decay: the multiplier m
  sigma_m: 1.0  # distance decay: σ of f(d) = 1 - exp(-d²/2σ²)/sqrt(2πσ²)
decision:
  occupied_threshold: 0.65  # label occupied above this (map_server default)
  empty_threshold: 0.25  # label empty below this (nav2 default)
output:
  png_scale: 4  # pixels per cell side in map.png and probability.png
  draw_path: true  # draw the robot's path on map.png
input:
  allow_unknown_columns: false  # ignore CSV columns outside the log contract
