/// \file model_file.h
/// A model file (docs/formats.md, "Model file"): a robot INI with the
/// fitted coefficients, the model variant ([model]) and the extension's
/// effects and terms ([extension]), as tailbeat discover --model-out writes
/// it and --model FILE reads it.
#ifndef TAILBEAT_MODEL_FILE_H
#define TAILBEAT_MODEL_FILE_H

#include <stdio.h>

#include "tailbeat/model.h"
#include "tailbeat/robot.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Reads a model file: the robot over the defaults, the variant and the
/// effects over tb_model_opts_default(). Unknown sections or keys, bad
/// values and bad terms are errors naming the file and line; the effects are
/// checked as tb_model_init() checks them. Nothing is written on error.
tb_status tb_model_file_load(const char *path, tb_robot *robot, tb_model_opts *opts);

/// Writes the robot, the variant and the effects (those that differ from
/// none) in the format tb_model_file_load() reads back exactly.
void tb_model_file_write(FILE *f, const tb_robot *robot, const tb_model_opts *opts);

#ifdef __cplusplus
}
#endif
#endif
