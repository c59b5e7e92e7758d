# A laboratory with two doorways (section 5, Fig. 9).
#
# An 8 m x 6 m laboratory with rough (diffuse) walls and two rectangular obstacles, a table and a
# cabinet.  Two doorways 0.9 m wide lead out of it: one in the north wall to a corridor, one in
# the east wall to a side room.  The robot drives north straight at the first doorway, backs up,
# and drives east straight at the second, so each is approached roughly perpendicularly, the
# case the doorway detector of section 5 assumes.  The corridor and the side room are free
# space the robot could reach; outside the building is unreachable.
#
# sonarmap simulate samples/worlds/laboratory.yaml --out samples/laboratory.csv
seed: 9
walls:
  - points: [[1.6, 6], [0, 6], [0, 0], [8, 0], [8, 2.6]]  # the lab, up to the east doorway
    surface: rough
  - points: [[8, 3.5], [8, 6], [2.5, 6]]  # the lab, from the east doorway to the north one
    surface: rough
  - points: [[0, 6], [0, 8.2], [8, 8.2], [8, 6]]  # the corridor beyond the north doorway
    surface: rough
  - points: [[8, 1.2], [10.5, 1.2], [10.5, 4.8], [8, 4.8]]  # the side room beyond the east one
    surface: rough
obstacles:
  - points: [[3.2, 1.0], [4.8, 1.0], [4.8, 2.0], [3.2, 2.0]]  # table
    surface: rough
  - points: [[5.6, 4.4], [6.8, 4.4], [6.8, 5.2], [5.6, 5.2]]  # cabinet
    surface: rough
doorways:
  - [[1.6, 6], [2.5, 6]]
  - [[8, 2.6], [8, 3.5]]
free:
  - [[0, 0], [8, 0], [8, 6], [0, 6]]
  - [[0, 6], [8, 6], [8, 8.2], [0, 8.2]]
  - [[8, 1.2], [10.5, 1.2], [10.5, 4.8], [8, 4.8]]
trajectory:
  waypoints: [[2.05, 0.8], [2.05, 4.8], [2.05, 3.05], [6.6, 3.05]]
  speed_m_s: 0.2
  scan_rate_hz: 2.5
noise:
  range_sigma_m: 0.01
  quantum_m: 0.01
  dropout: 0.02
  odometry_xy_sigma_m: 0.005
  odometry_theta_sigma_deg: 0.2
