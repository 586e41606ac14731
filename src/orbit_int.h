// The stages of tb_orbit_fit(), private to the library. orbit.c runs them in
// order (the outline is tb_orbit_fit itself); orbit_se.c holds the uncertainty
// stages (orbit_se.h). They share one state, `orbit_fit` (orbit_state.h); unit
// tests run single stages on hand-made inputs.
#ifndef TB_ORBIT_INT_H
#define TB_ORBIT_INT_H

#include "orbit_se.h"
#include "orbit_state.h"

// Checks the request, clears *out and fills s from the options and the
// trajectory's metadata. s needs orbit_free() afterwards, whatever the result.
tb_status orbit_init(orbit_fit *s, const tb_traj *tr, const tb_orbit_opts *opts, tb_orbit *out);
// Valid samples inside the requested bounds; the whole of them is the window.
tb_status orbit_samples(orbit_fit *s, const tb_traj *tr);
// Drops the start-up transient (unless the window was given).
tb_status orbit_window(orbit_fit *s);
// Angular rate by regression of the angle about the fitted (moving) centre
// s->par, unwrapped with the guess s->omega; sets revolutions and yaw sign.
tb_status orbit_period(orbit_fit *s);
void orbit_free(orbit_fit *s);

#endif
