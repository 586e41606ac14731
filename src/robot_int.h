// The robot file's keys, for the readers of files that contain a robot (the
// model file): private to the library.
#ifndef TB_ROBOT_INT_H
#define TB_ROBOT_INT_H

#include "ini.h"
#include "tailbeat/robot.h"

// The robot file's sections, NULL-terminated.
extern const char *const TB_ROBOT_SECTIONS[];

// The value of one key of ini->section into r; TB_ERR_INPUT naming the file
// and line for an unknown key or a bad value.
tb_status tb_robot_read_key(tb_robot *r, const tb_ini *ini, const char *key, const char *val);

#endif
