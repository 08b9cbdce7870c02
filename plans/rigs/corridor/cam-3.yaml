format: micad-camera/1
camera: "cam-3"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[701.0, 0.0, 643.4], [0.0, 701.0, 512.3], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.226, 0.055, 0.0, 0.0, -0.002]   # k1, k2, p1, p2, k3
rvec: [-3.138058995, 0.0, 0.016431005]   # world -> camera, rad
tvec: [-8.066105257, 2.488701752, 3.283353404]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
