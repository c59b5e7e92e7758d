# A cluttered office.
#
# A 7 m x 5 m office: rough plaster walls, a smooth glass window wall to the east, a door in
# the north wall to the hall.  Inside: three desks, three chairs, a smooth metal filing
# cabinet, a bookshelf, a round column and a plant pot, so that readings meet furniture
# edges at every turn and sound mirrored by the window and the cabinet comes back late.
# The robot drives one loop around the middle desk; its odometry drifts slightly.
#
# sonarmap simulate samples/worlds/office.yaml --out samples/office.csv
seed: 21
surfaces:
  glass: {kind: specular, critical_angle_deg: 10}
  metal: {kind: specular, critical_angle_deg: 15}
walls:
  - {points: [[3.2, 5], [0, 5], [0, 0], [7, 0]], surface: rough}
  - {points: [[7, 0], [7, 5]], surface: glass}  # window
  - {points: [[7, 5], [4.1, 5]], surface: rough}
  - {points: [[3.2, 5], [3.2, 6.5]], surface: rough}  # the hall beyond the door
  - {points: [[4.1, 5], [4.1, 6.5]], surface: rough}
obstacles:
  - {points: [[0.6, 0.4], [2.0, 0.4], [2.0, 1.1], [0.6, 1.1]], surface: rough}  # desk
  - {points: [[4.2, 0.4], [5.6, 0.4], [5.6, 1.1], [4.2, 1.1]], surface: rough}  # desk
  - {points: [[2.4, 2.9], [3.8, 2.9], [3.8, 3.6], [2.4, 3.6]], surface: rough}  # desk
  - {points: [[1.1, 1.25], [1.55, 1.25], [1.55, 1.7], [1.1, 1.7]], surface: rough}  # chair
  - {points: [[4.7, 1.25], [5.15, 1.25], [5.15, 1.7], [4.7, 1.7]], surface: rough}  # chair
  - {points: [[2.9, 3.75], [3.35, 3.75], [3.35, 4.2], [2.9, 4.2]], surface: rough}  # chair
  - {points: [[6.4, 3.8], [6.9, 3.8], [6.9, 4.9], [6.4, 4.9]], surface: metal}  # filing cabinet
  - {points: [[0.1, 2.4], [0.45, 2.4], [0.45, 4.2], [0.1, 4.2]], surface: rough}  # bookshelf
  - {points: [[5.60, 3.30], [5.51, 3.51], [5.30, 3.60], [5.09, 3.51], [5.00, 3.30], [5.09, 3.09], [5.30, 3.00], [5.51, 3.09]],
     surface: rough}  # column, 0.6 m across
  - {points: [[0.15, 4.5], [0.45, 4.5], [0.45, 4.8], [0.15, 4.8]], surface: rough}  # plant pot
doorways:
  - [[3.2, 5], [4.1, 5]]
free:
  - [[0, 0], [7, 0], [7, 5], [0, 5]]
  - [[3.2, 5], [4.1, 5], [4.1, 6.5], [3.2, 6.5]]
trajectory:
  waypoints: [[1.0, 2.15], [6.0, 2.15], [6.0, 3.4], [5.9, 4.55], [1.0, 4.55], [1.0, 2.15]]
  speed_m_s: 0.2
  scan_rate_hz: 2.5
noise:
  range_sigma_m: 0.01
  quantum_m: 0.01
  dropout: 0.03
  odometry_xy_sigma_m: 0.005
  odometry_theta_sigma_deg: 0.3
