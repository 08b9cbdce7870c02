# Floor beacons of the simulated `corridor` rig: always-lit IR markers on the floor, at surveyed
# positions (m, scene frame), spread over each camera's image (its corners and edges too) and
# clear of the obstacles; every frame set checks each camera's pose against the ones it sees
# (runtime/localization/beacons.py).
format: micad-markers/1
markers:   # scene frame, metres
  - {id: "b-cam-1-1", xyz: [1.912, 4.518, 0.0]}
  - {id: "b-cam-1-2", xyz: [1.912, 0.414, 0.0]}
  - {id: "b-cam-1-3", xyz: [0.7, 2.476, 0.0]}
  - {id: "b-cam-1-4", xyz: [3.13, 2.476, 0.0]}
  - {id: "b-cam-1-5", xyz: [1.309, 3.442, 0.0]}
  - {id: "b-cam-1-6", xyz: [2.517, 3.444, 0.0]}
  - {id: "b-cam-1-7", xyz: [1.306, 1.506, 0.0]}
  - {id: "b-cam-2-1", xyz: [7.777, 4.548, 0.0]}
  - {id: "b-cam-2-2", xyz: [7.766, 0.459, 0.0]}
  - {id: "b-cam-2-3", xyz: [3.781, 2.503, 0.0]}
  - {id: "b-cam-2-4", xyz: [6.204, 2.503, 0.0]}
  - {id: "b-cam-2-5", xyz: [3.036, 3.546, 0.0]}
  - {id: "b-cam-2-6", xyz: [6.946, 3.542, 0.0]}
  - {id: "b-cam-2-7", xyz: [3.039, 1.458, 0.0]}
  - {id: "b-cam-3-1", xyz: [6.842, 2.49, 0.0]}
  - {id: "b-cam-3-2", xyz: [9.247, 2.49, 0.0]}
  - {id: "b-cam-3-3", xyz: [7.451, 3.45, 0.0]}
  - {id: "b-cam-3-4", xyz: [8.648, 3.445, 0.0]}
  - {id: "b-cam-3-5", xyz: [7.45, 1.529, 0.0]}
  - {id: "b-cam-3-6", xyz: [8.649, 1.533, 0.0]}
  - {id: "b-cam-3-7", xyz: [7.463, 2.49, 0.0]}
