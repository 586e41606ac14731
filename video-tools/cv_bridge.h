// The only door to OpenCV: a C API of opaque handles implemented in
// cv_bridge.cpp. No OpenCV type appears here. Private to the library.
#ifndef TB_CV_BRIDGE_H
#define TB_CV_BRIDGE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

// ---- video reading, background and detection (tracker) ----

// ---- video writing, drawing, calibration (renderer, calib) ----

#ifdef __cplusplus
}
#endif
#endif
