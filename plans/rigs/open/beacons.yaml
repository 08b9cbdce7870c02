# Floor beacons of the simulated `open` rig: always-lit IR markers on the floor, at surveyed
# positions (m, scene frame), spread over each camera's image (its corners and edges too) and
# clear of the obstacles; every frame set checks each camera's pose against the ones it sees
# (runtime/localization/beacons.py).
format: micad-markers/1
markers:   # scene frame, metres
  - {id: "b-cam-1-1", xyz: [0.75, 1.967, 0.0]}
  - {id: "b-cam-1-2", xyz: [3.171, 1.967, 0.0]}
  - {id: "b-cam-1-3", xyz: [1.362, 2.931, 0.0]}
  - {id: "b-cam-1-4", xyz: [2.566, 2.928, 0.0]}
  - {id: "b-cam-1-5", xyz: [3.891, 2.993, 0.0]}
  - {id: "b-cam-1-6", xyz: [1.359, 0.998, 0.0]}
  - {id: "b-cam-1-7", xyz: [2.568, 1.001, 0.0]}
  - {id: "b-cam-2-1", xyz: [2.826, 2.036, 0.0]}
  - {id: "b-cam-2-2", xyz: [5.236, 2.036, 0.0]}
  - {id: "b-cam-2-3", xyz: [2.093, 3.069, 0.0]}
  - {id: "b-cam-2-4", xyz: [3.427, 2.998, 0.0]}
  - {id: "b-cam-2-5", xyz: [4.631, 3.0, 0.0]}
  - {id: "b-cam-2-6", xyz: [2.106, 1.011, 0.0]}
  - {id: "b-cam-2-7", xyz: [3.43, 1.079, 0.0]}
