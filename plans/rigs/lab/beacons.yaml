# Floor beacons of the simulated `lab` rig: always-lit IR markers on the floor, at surveyed
# positions (m, scene frame), spread over each camera's image (its corners and edges too) and
# clear of the obstacles; every frame set checks each camera's pose against the ones it sees
# (runtime/localization/beacons.py).
format: micad-markers/1
markers:   # scene frame, metres
  - {id: "b-cam-1-1", xyz: [1.443, 3.879, 0.0]}
  - {id: "b-cam-1-2", xyz: [4.015, 4.69, 0.0]}
  - {id: "b-cam-1-3", xyz: [5.279, 0.897, 0.0]}
  - {id: "b-cam-1-4", xyz: [0.927, 1.599, 0.0]}
  - {id: "b-cam-1-5", xyz: [3.204, 2.339, 0.0]}
  - {id: "b-cam-1-6", xyz: [1.205, 2.69, 0.0]}
  - {id: "b-cam-1-7", xyz: [2.336, 3.058, 0.0]}
  - {id: "b-cam-2-1", xyz: [2.839, 4.374, 0.0]}
  - {id: "b-cam-2-2", xyz: [5.263, 5.836, 0.0]}
  - {id: "b-cam-2-3", xyz: [7.698, 7.294, 0.0]}
  - {id: "b-cam-2-4", xyz: [7.404, 2.272, 0.0]}
  - {id: "b-cam-2-5", xyz: [9.798, 3.718, 0.0]}
  - {id: "b-cam-2-6", xyz: [5.29, 3.409, 0.0]}
  - {id: "b-cam-2-7", xyz: [7.39, 4.671, 0.0]}
  - {id: "b-cam-3-1", xyz: [7.122, 4.49, 0.0]}
  - {id: "b-cam-3-2", xyz: [8.725, 6.715, 0.0]}
  - {id: "b-cam-3-3", xyz: [10.391, 2.11, 0.0]}
  - {id: "b-cam-3-4", xyz: [12.018, 4.322, 0.0]}
  - {id: "b-cam-3-5", xyz: [13.551, 6.531, 0.0]}
  - {id: "b-cam-3-6", xyz: [9.658, 4.538, 0.0]}
  - {id: "b-cam-3-7", xyz: [11.078, 6.492, 0.0]}
