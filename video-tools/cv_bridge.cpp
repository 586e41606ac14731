// OpenCV bridge: the one C++ file; exposes cv_bridge.h's C API.
#include "cv_bridge.h"

#include <opencv2/core.hpp>

// ---- video reading, background and detection (tracker) ----

// ---- video writing, drawing, calibration (renderer, calib) ----
