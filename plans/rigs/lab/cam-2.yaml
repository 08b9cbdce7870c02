format: micad-camera/1
camera: "cam-2"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[695.8, 0.0, 635.1], [0.0, 695.8, 513.2], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.236, 0.061, 0.0, 0.0, -0.004]   # k1, k2, p1, p2, k3
rvec: [3.018494844, 0.837102706, -0.009651425]   # world -> camera, rad
tvec: [-7.491882147, 0.192024965, 3.244337886]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
