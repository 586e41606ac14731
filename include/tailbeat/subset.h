/// \file subset.h
/// Subsets of a campaign's trials (KEY=V1,V2,...) and step names of the
/// extended model, as discovery's options and command line give them.
#ifndef TAILBEAT_SUBSET_H
#define TAILBEAT_SUBSET_H

#include <stdbool.h>

#include "tailbeat/campaign.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Checks a subset specification KEY=V1,V2,... where KEY is amp_deg, bias_deg,
/// freq_hz (numbers, matched to 1e-6), group or trial (names). TB_ERR_INPUT
/// with the reason when it is malformed.
tb_status tb_subset_parse(const char *spec);
/// Checks a step name (tb_discover_opts.probe): a listed effect other than
/// none, or a library term EQ:TERM. TB_ERR_INPUT with the reason otherwise.
tb_status tb_step_parse(const char *step);
/// True when the manifest row matches a specification tb_subset_parse accepts.
bool tb_subset_match(const char *spec, const tb_trial *row);

#ifdef __cplusplus
}
#endif
#endif
