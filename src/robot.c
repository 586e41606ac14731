// Robot parameters: defaults (Table 1, Secs 3.2, 4.1, 4.2) and the INI format.
#include "tailbeat/robot.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"
#include "ini.h"
#include "robot_int.h"

tb_robot tb_robot_default(void)
{
    tb_robot r = {
        .mass_kg = 0.311, .c_m = 0.07, .area_m2 = 0.0108, .inertia_kgm2 = 5.0797e-4,
        .added_mass_x_kg = 0.0621, .added_mass_y_kg = 0.2299, .added_inertia_kgm2 = 1.0413e-4,
        .tail_length_m = 0.08, .tail_depth_m = 0.025, .rho_kgm3 = 1000,
        .cd = 0.2231, .cl_beta = 4.50, .kd_kgm2 = 11.29e-4,
        .cd0 = 0.1936, .cd1 = 0.1412, .kd0_kgm2 = 9.655e-4, .kd1_kgm2 = 4.383e-4,
        .cl_bias = 0.935, .cd_bias = 0.2131, .kd_bias_kgm2 = 1.144e-3,
        .cd0_bias = NAN, .cd1_bias = NAN, .kd0_bias_kgm2 = NAN, .kd1_bias_kgm2 = NAN,
    };
    return r;
}

typedef struct key_def {
    const char *section, *key;
    size_t off;
    int positive;   // 1: must be > 0; 0: must be >= 0; -1: any finite; 2: NaN allowed (unset)
    const char *comment;
} key_def;

#define K(s, k, f, p, c) {s, k, offsetof(tb_robot, f), p, c}
static const key_def KEYS[] = {
    K("body", "mass", mass_kg, 1, "m_b, kg"),
    K("body", "c", c_m, 0, "body centre to tail joint, m"),
    K("body", "area", area_m2, 1, "S, m^2"),
    K("body", "inertia", inertia_kgm2, 1, "J_bz, kg m^2"),
    K("body", "added_mass_x", added_mass_x_kg, 0, "-X_{dV_Cx}, kg"),
    K("body", "added_mass_y", added_mass_y_kg, 0, "-Y_{dV_Cy}, kg"),
    K("body", "added_inertia", added_inertia_kgm2, 0, "-N_{d omega_z}, kg m^2"),
    K("tail", "length", tail_length_m, 0, "L, m"),
    K("tail", "depth", tail_depth_m, 0, "d, m"),
    K("water", "density", rho_kgm3, 1, "rho, kg/m^3"),
    K("hydro", "cd", cd, 0, "C_D (constant-drag model)"),
    K("hydro", "cl_beta", cl_beta, -1, "C_L_beta, 1/rad (lift from angle of attack, eq. 20)"),
    K("hydro", "kd", kd_kgm2, 0, "K_D, kg m^2"),
    K("adapt", "cd0", cd0, 0, "C'_D0 (eq. 29)"),
    K("adapt", "cd1", cd1, -1, "C'_D1, 1/rad^2"),
    K("adapt", "kd0", kd0_kgm2, 0, "K'_D0, kg m^2 (eq. 30)"),
    K("adapt", "kd1", kd1_kgm2, -1, "K'_D1, kg m^2/rad"),
    K("bias_lift", "cl_bias", cl_bias, -1, "C'_L_beta, 1/rad (lift from the bias, eq. 31)"),
    K("bias_lift", "cd", cd_bias, 0, "C_D identified with lift (31)"),
    K("bias_lift", "kd", kd_bias_kgm2, 0, "K_D identified with lift (31), kg m^2"),
    K("bias_lift", "cd0", cd0_bias, 2, "adaptation (29) with lift (31); unset until identified"),
    K("bias_lift", "cd1", cd1_bias, 2, "1/rad^2"),
    K("bias_lift", "kd0", kd0_bias_kgm2, 2, "kg m^2"),
    K("bias_lift", "kd1", kd1_bias_kgm2, 2, "kg m^2/rad"),
};
#undef K
#define NKEYS (sizeof KEYS / sizeof KEYS[0])

static double *field(tb_robot *r, const key_def *k) { return (double *)((char *)r + k->off); }
static double cfield(const tb_robot *r, const key_def *k) { return *(const double *)((const char *)r + k->off); }

static tb_status check_value(const key_def *k, double v, const char *where, int line)
{
    char loc[512];
    if (line > 0) snprintf(loc, sizeof loc, "%s:%d", where, line);
    else snprintf(loc, sizeof loc, "%s", where);
    if (isnan(v) && k->positive == 2) return TB_OK;
    if (!isfinite(v)) return tb_fail(TB_ERR_INPUT, "%s: [%s] %s must be a finite number", loc, k->section, k->key);
    if (k->positive == 1 && !(v > 0))
        return tb_fail(TB_ERR_INPUT, "%s: [%s] %s must be > 0, got %g", loc, k->section, k->key, v);
    if (k->positive == 0 && !(v >= 0))
        return tb_fail(TB_ERR_INPUT, "%s: [%s] %s must be >= 0, got %g", loc, k->section, k->key, v);
    return TB_OK;
}

tb_status tb_robot_validate(const tb_robot *r, const char *where)
{
    for (size_t i = 0; i < NKEYS; i++) {
        tb_status st = check_value(&KEYS[i], cfield(r, &KEYS[i]), where ? where : "robot", 0);
        if (st) return st;
    }
    return TB_OK;
}


const char *const TB_ROBOT_SECTIONS[] = {"body", "tail", "water", "hydro", "adapt", "bias_lift", NULL};

tb_status tb_robot_read_key(tb_robot *r, const tb_ini *ini, const char *key, const char *val)
{
    const char *path = ini->path, *section = ini->section;
    size_t i;
    for (i = 0; i < NKEYS; i++)
        if (strcmp(KEYS[i].section, section) == 0 && strcmp(KEYS[i].key, key) == 0) break;
    if (i == NKEYS) return tb_fail(TB_ERR_INPUT, "%s:%d: unknown key '%s' in [%s]", path, ini->lineno, key, section);
    double v;
    if (!tb_parse_double(val, &v) || (isnan(v) && KEYS[i].positive != 2))
        return tb_fail(TB_ERR_INPUT, "%s:%d: [%s] %s: '%s' is not a finite number%s", path, ini->lineno, section, key, val,
                       tb_number_note(val));
    tb_status st = check_value(&KEYS[i], v, path, ini->lineno);
    if (st == TB_OK) *field(r, &KEYS[i]) = v;
    return st;
}

tb_status tb_robot_load(const char *path, tb_robot *out)
{
    tb_ini ini;
    tb_status st = tb_ini_open(&ini, path, TB_ROBOT_SECTIONS);
    if (st) return st;
    tb_robot r = tb_robot_default();
    char *key, *val;
    bool more = true;
    while (st == TB_OK && (st = tb_ini_next(&ini, &key, &val, &more)) == TB_OK && more) st = tb_robot_read_key(&r, &ini, key, val);
    // Keys left out keep their defaults, but a file with none at all is more
    // likely truncated or the wrong file than a request for the defaults.
    if (st == TB_OK && ini.nkeys == 0)
        st = tb_fail(TB_ERR_INPUT, "%s:%d: no parameters (empty file?); omit --robot for the built-in robot", path, ini.lineno);
    tb_ini_close(&ini);
    if (st == TB_OK) *out = r;
    return st;
}

void tb_robot_write(FILE *f, const tb_robot *r)
{
    const char *sec = "";
    for (size_t i = 0; i < NKEYS; i++) {
        if (strcmp(sec, KEYS[i].section) != 0) {
            sec = KEYS[i].section;
            fprintf(f, "%s[%s]\n", i ? "\n" : "", sec);
        }
        double v = cfield(r, &KEYS[i]);
        if (isnan(v)) fprintf(f, "%s = nan ; %s\n", KEYS[i].key, KEYS[i].comment);
        else fprintf(f, "%s = %.10g ; %s\n", KEYS[i].key, v, KEYS[i].comment);
    }
}
