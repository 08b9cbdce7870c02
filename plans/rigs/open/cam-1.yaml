format: micad-camera/1
camera: "cam-1"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[698.4, 0.0, 641.5], [0.0, 698.4, 508.5], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.224, 0.054, 0.0, 0.0, -0.002]   # k1, k2, p1, p2, k3
rvec: [-3.136326826, 0.0, 0.013684925]   # world -> camera, rad
tvec: [-1.971953368, 1.983172021, 3.227759076]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
