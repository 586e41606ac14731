// The uncertainty stages of tb_orbit_fit() (orbit_se.c): the influence of
// each sample on the estimates, then their covariance. Private to the library.
#ifndef TB_ORBIT_SE_H
#define TB_ORBIT_SE_H

#include "orbit_state.h"

// Influence of each sample on the estimates.
tb_status orbit_influences(orbit_fit *s);
// Covariance of the estimates: moving-block bootstrap, or naive.
tb_status orbit_covariance(orbit_fit *s);

#endif
