format: micad-camera/1
camera: "cam-2"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[700.2, 0.0, 636.4], [0.0, 700.2, 513.7], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.231, 0.058, 0.0, 0.0, -0.003]   # k1, k2, p1, p2, k3
rvec: [3.13286124, 0.0, 0.005467915]   # world -> camera, rad
tvec: [-4.011080206, 2.027700515, 3.158443636]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
