# The paper's room with smooth walls (section 6, Fig. 6).
#
# A 6 m x 4.5 m room whose walls are smooth (specular: painted plaster and glass), with one rough
# cabinet.  The robot moves along the south wall, 1 m from it, and scans from 15 positions 0.3 m
# apart, firing one full interlaced cycle of the ring at each (even round, odd round).  Sound
# meeting a wall more than 15 degrees off its normal is mirrored on: it returns nothing, or
# comes back from the cabinet or a corner along a longer path, a multiple reflection (section 4,
# Fig. 4) that places a phantom obstacle behind a wall.  Fused with configs/quadratic.yaml the
# walls break and cells behind them turn empty (Fig. 7).
#
# sonarmap simulate samples/worlds/specular_room.yaml --out samples/specular_room.csv
seed: 6
walls:
  - points: [[0, 0], [6, 0], [6, 4.5], [0, 4.5], [0, 0]]
    surface: smooth
obstacles:
  - points: [[4.6, 3.3], [5.6, 3.3], [5.6, 4.0], [4.6, 4.0]]  # cabinet
    surface: rough
free:
  - [[0, 0], [6, 0], [6, 4.5], [0, 4.5]]
trajectory:
  stops:
    - [1.0, 1.0, 0]
    - [1.3, 1.0, 0]
    - [1.6, 1.0, 0]
    - [1.9, 1.0, 0]
    - [2.2, 1.0, 0]
    - [2.5, 1.0, 0]
    - [2.8, 1.0, 0]
    - [3.1, 1.0, 0]
    - [3.4, 1.0, 0]
    - [3.7, 1.0, 0]
    - [4.0, 1.0, 0]
    - [4.3, 1.0, 0]
    - [4.6, 1.0, 0]
    - [4.9, 1.0, 0]
    - [5.2, 1.0, 0]
  speed_m_s: 0.2
  scan_rate_hz: 2.5
noise:
  range_sigma_m: 0.01
  quantum_m: 0.01
