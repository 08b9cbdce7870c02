format: micad-camera/1
camera: "cam-1"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[697.5, 0.0, 642.1], [0.0, 697.5, 512.9], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.219, 0.05, 0.0, 0.0, -0.002]   # k1, k2, p1, p2, k3
rvec: [-3.132846938, 0.0, -0.010935813]   # world -> camera, rad
tvec: [-1.922439413, 2.471950733, 3.218351484]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
