"""Camera sources behind one function (`open_camera`), frames and frames folders.

A frame is (camera id, time of the grab on the executive's clock, 8- or 16-bit grayscale image);
real cameras (OpenCV), recorded frames folders and the simulated IR cameras all deliver them.
"""
