// The campaign as discovery loads it (private to analysis/): the trials'
// samples, glitch rejection, measured starts.
#ifndef TB_TRIALS_H
#define TB_TRIALS_H

#include <stdbool.h>

#include "trajfit.h"

// Frees every trial's samples and zeroes *c.
void dz_campaign_free(dz_campaign *c);
// Median of v[0..n) (sorts v).
double dz_median(double *v, int n);

#endif
