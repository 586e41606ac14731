/// \file tailbeat.h
/// Umbrella header: the whole public API of libtailbeat.
#ifndef TAILBEAT_H
#define TAILBEAT_H

#include "tailbeat/status.h"
#include "tailbeat/robot.h"
#include "tailbeat/model_file.h"
#include "tailbeat/model.h"
#include "tailbeat/terms.h"
#include "tailbeat/sim.h"
#include "tailbeat/steady.h"
#include "tailbeat/sweep.h"
#include "tailbeat/traj.h"
#include "tailbeat/orbit.h"
#include "tailbeat/campaign.h"
#include "tailbeat/calib_file.h"
#include "tailbeat/video.h"
#include "tailbeat/identify.h"
#include "tailbeat/compare.h"
#include "tailbeat/import.h"
#include "tailbeat/report.h"
#include "tailbeat/fmt.h"
#include "tailbeat/batch.h"
#include "tailbeat/discover.h"
#include "tailbeat/effect.h"
#include "tailbeat/subset.h"
#include "tailbeat/synth.h"
#include "tailbeat/design.h"

#endif
