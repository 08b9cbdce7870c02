format: micad-camera/1
camera: "cam-2"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[699.6, 0.0, 637.7], [0.0, 699.6, 509.0], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.24, 0.063, 0.0, 0.0, -0.004]   # k1, k2, p1, p2, k3
rvec: [3.136345924, 0.0, -0.008210972]   # world -> camera, rad
tvec: [-4.983210723, 2.516789277, 3.21300212]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
