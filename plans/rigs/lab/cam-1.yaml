format: micad-camera/1
camera: "cam-1"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[701.3, 0.0, 642.7], [0.0, 701.3, 509.4], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.221, 0.052, 0.0, 0.0, -0.002]   # k1, k2, p1, p2, k3
rvec: [-3.096897789, -0.490500423, -0.009819891]   # world -> camera, rad
tvec: [-2.584338066, 1.246443902, 3.175291224]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
