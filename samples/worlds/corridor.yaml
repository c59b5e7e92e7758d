# A long corridor with mixed smooth and rough walls.
#
# A corridor 20 m long and 2 m wide whose walls alternate between rough (diffuse) stretches and
# smooth (specular) ones: glass partitions, polished panels.  Along the smooth stretches the
# side transducers see the wall only near its normal, and sound mirrored down the corridor
# comes back late or not at all.  A side door in the south wall opens into a store room.  The
# robot drives the length of the corridor along its centre line; its odometry drifts.
#
# sonarmap simulate samples/worlds/corridor.yaml --out samples/corridor.csv
seed: 12
surfaces:
  glass: {kind: specular, critical_angle_deg: 10}
walls:
  - {points: [[0, 2], [6, 2]], surface: rough}
  - {points: [[6, 2], [12, 2]], surface: glass}
  - {points: [[12, 2], [16, 2]], surface: rough}
  - {points: [[16, 2], [20, 2]], surface: smooth}
  - {points: [[20, 2], [20, 0], [15, 0]], surface: rough}
  - {points: [[15, 0], [10, 0]], surface: smooth}
  - {points: [[9.1, 0], [5, 0]], surface: rough}
  - {points: [[5, 0], [0, 0]], surface: smooth}
  - {points: [[0, 0], [0, 2]], surface: rough}
  - {points: [[10, 0], [10, -2.5], [7, -2.5], [7, 0]], surface: rough}  # the store room
doorways:
  - [[9.1, 0], [10, 0]]
free:
  - [[0, 0], [20, 0], [20, 2], [0, 2]]
  - [[7, -2.5], [10, -2.5], [10, 0], [7, 0]]
trajectory:
  waypoints: [[0.8, 1.0], [19.2, 1.0]]
  speed_m_s: 0.3
  scan_rate_hz: 2.5
noise:
  range_sigma_m: 0.01
  quantum_m: 0.01
  dropout: 0.02
  odometry_xy_sigma_m: 0.01
  odometry_theta_sigma_deg: 0.3
