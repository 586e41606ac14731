// Resampling and subsets of discovery (private to analysis/): the options of
// a declared subset's own discovery, its answer, and whether the leading
// cause holds across subsets and resamples.
#ifndef TB_RESAMPLE_H
#define TB_RESAMPLE_H

#include "tailbeat/discover.h"

// The options of the discovery on declared subset k of the whole set's
// options `o`: the subset's trials, from the whole set's base model (robot
// `base_robot`, nb base coefficients refitted), with the whole set's leading
// step (in `whole`) fitted on the side; no resampling, plots or progress.
tb_discover_opts dz_subset_opts(const tb_discover_opts *o, int k, const tb_discovery *whole, tb_robot base_robot,
                                int nb);
// Records the subset's discovery d (status st) in its answer a.
void dz_subset_record(tb_subset_answer *a, tb_status st, const tb_discovery *d, const char *probe);
// The leading cause is stable when every subset that ran names the whole set's.
void dz_judge_leading(tb_discovery *out);

#endif
