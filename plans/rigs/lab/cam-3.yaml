format: micad-camera/1
camera: "cam-3"
image_size: [1280, 1024]   # width, height (px)
camera_matrix: [[699.1, 0.0, 640.6], [0.0, 699.1, 515.5], [0.0, 0.0, 1.0]]   # px
dist_coeffs: [-0.214, 0.048, 0.0, 0.0, -0.001]   # k1, k2, p1, p2, k3
rvec: [-2.791436181, -1.422307775, 0.014569714]   # world -> camera, rad
tvec: [-10.56323516, -5.1629331, 3.311296536]   # m
floor: {rms_m: 0.0011}   # the simulated cameras' calibration error on the LED plane (p95 over seeds: drivers/sim/ir_camera.py; a simulated run states its own cameras': drivers/sim/calibrated_rig.py)
