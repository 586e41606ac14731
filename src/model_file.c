// The model file: a robot INI plus [model] (the variant) and [extension]
// (the effects and terms), in the units of the CLI's effect options.
#include "tailbeat/model_file.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"
#include "ini.h"
#include "robot_int.h"
#include "tailbeat/terms.h"

static const char *const SECTIONS[] = {"body", "tail", "water", "hydro", "adapt", "bias_lift", "model", "extension", NULL};

// Exactly n comma-separated finite numbers ("A" or "A,B") into v[0..n).
static tb_status numbers(const tb_ini *ini, const char *key, const char *val, int n, double *v)
{
    char buf[256];
    snprintf(buf, sizeof buf, "%s", val);
    int k = 0;
    for (char *p = buf, *e;; p = e + 1) {
        e = strchr(p, ',');
        if (e) *e = '\0';
        if (k == n)
            return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] %s: expected %d number%s, got '%s'", ini->path, ini->lineno,
                           key, n, n > 1 ? "s" : "", val);
        char *tok = tb_trim(p);
        if (!tb_parse_double(tok, &v[k]) || !isfinite(v[k]))
            return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] %s: '%s' is not a finite number%s", ini->path, ini->lineno, key,
                           tok, tb_number_note(tok));
        k++;
        if (!e) break;
    }
    if (k != n)
        return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] %s: expected %d numbers 'A,B', got '%s'", ini->path, ini->lineno,
                       key, n, val);
    return TB_OK;
}

static tb_status model_key(const tb_ini *ini, const char *key, const char *val, tb_model_opts *o)
{
    if (strcmp(key, "drag") == 0) {
        if (strcmp(val, "fixed") == 0) o->drag = TB_DRAG_FIXED;
        else if (strcmp(val, "adapted") == 0) o->drag = TB_DRAG_ADAPTED;
        else return tb_fail(TB_ERR_INPUT, "%s:%d: [model] drag must be fixed or adapted, got '%s'", ini->path, ini->lineno, val);
    } else if (strcmp(key, "lift") == 0) {
        if (strcmp(val, "beta") == 0) o->lift = TB_LIFT_BETA;
        else if (strcmp(val, "bias") == 0) o->lift = TB_LIFT_BIAS;
        else return tb_fail(TB_ERR_INPUT, "%s:%d: [model] lift must be beta or bias, got '%s'", ini->path, ini->lineno, val);
    } else if (strcmp(key, "body_motion") == 0) {
        if (strcmp(val, "true") == 0) o->body_motion = true;
        else if (strcmp(val, "false") == 0) o->body_motion = false;
        else return tb_fail(TB_ERR_INPUT, "%s:%d: [model] body_motion must be true or false, got '%s'", ini->path, ini->lineno, val);
    } else {
        return tb_fail(TB_ERR_INPUT, "%s:%d: unknown key '%s' in [model] (known: drag, lift, body_motion)", ini->path,
                       ini->lineno, key);
    }
    return TB_OK;
}

// "law = COEF~FACTOR=C1" (cd~amp=0.3): a coefficient law, repeatable.
static tb_status law_key(const tb_ini *ini, const char *val, tb_effects *fx)
{
    const char *tilde = strchr(val, '~'), *eq = strchr(val, '=');
    int coef, factor;
    bool named = tilde && eq && eq > tilde &&
                 tb_law_lookup(val, (size_t)(tilde - val), tilde + 1, (size_t)(eq - tilde - 1), &coef, &factor);
    char *end = NULL;
    double c1 = eq ? strtod(eq + 1, &end) : NAN;
    if (!named || !end || end == eq + 1 || *end || !isfinite(c1))
        return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] law '%s': expected COEF~FACTOR=C1, COEF one of cd, kd, cl_beta, "
                       "tail_depth and FACTOR one of abs(bias), bias^2, amp, amp^2, freq", ini->path, ini->lineno, val);
    for (int k = 0; k < fx->nlaws; k++)
        if ((int)fx->law[k].coef == coef && (int)fx->law[k].factor == factor)
            return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] law %s~%s given twice", ini->path, ini->lineno,
                           tb_law_coef_name(coef), tb_law_factor_name(factor));
    if (fx->nlaws >= TB_MAX_LAWS)
        return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] more than %d laws", ini->path, ini->lineno, TB_MAX_LAWS);
    fx->law[fx->nlaws++] = (tb_law){.coef = (tb_law_coef)coef, .factor = (tb_law_factor)factor, .c1 = c1};
    return TB_OK;
}

static tb_status extension_key(const tb_ini *ini, const char *key, const char *val, tb_effects *fx)
{
    double v[2];
    tb_status st;
    if (strcmp(key, "term") == 0) {
        tb_term t;
        st = tb_term_parse(val, &t);
        if (st == TB_OK && !strchr(val, '=')) st = tb_fail(TB_ERR_INPUT, "term '%s': expected EQ:TERM=COEF", val);
        if (st == TB_OK) st = tb_effects_add_term(fx, &t);
        if (st) {
            char why[512]; // (the message is rewritten from itself)
            snprintf(why, sizeof why, "%s", tb_last_error());
            return tb_fail(TB_ERR_INPUT, "%s:%d: [extension] %s", ini->path, ini->lineno, why);
        }
        return TB_OK;
    }
    if (strcmp(key, "law") == 0) return law_key(ini, val, fx);
    static const struct { const char *key; int n; } K[] = {
        {"current", 2}, {"servo_tau", 1}, {"bias_offset_deg", 1}, {"aoa_drag", 2},
        {"linear_drag", 1}, {"tail_flex", 2}, {"timebase", 1},
    };
    size_t i;
    for (i = 0; i < sizeof K / sizeof K[0]; i++)
        if (strcmp(K[i].key, key) == 0) break;
    if (i == sizeof K / sizeof K[0])
        return tb_fail(TB_ERR_INPUT, "%s:%d: unknown key '%s' in [extension] (known: current, servo_tau, bias_offset_deg, "
                       "aoa_drag, linear_drag, tail_flex, timebase, term, law)", ini->path, ini->lineno, key);
    if ((st = numbers(ini, key, val, K[i].n, v))) return st;
    switch (i) {
    case 0: fx->current_vx_mps = v[0]; fx->current_vy_mps = v[1]; break;
    case 1: fx->servo_tau_s = v[0]; break;
    case 2: fx->bias_offset_rad = v[0] * M_PI / 180; break;
    case 3: fx->aoa_cd1 = v[0]; fx->aoa_kd1_kgm2 = v[1]; break;
    case 4: fx->linear_drag_nspm = v[0]; break;
    case 5: fx->flex_gain = v[0]; fx->flex_lag_rad = v[1]; break;
    default: fx->timebase_scale = v[0]; break;
    }
    return TB_OK;
}

tb_status tb_model_file_load(const char *path, tb_robot *robot, tb_model_opts *opts)
{
    tb_ini ini;
    tb_status st = tb_ini_open(&ini, path, SECTIONS);
    if (st) return st;
    ini.repeatable = "extension.term extension.law";
    tb_robot r = tb_robot_default();
    tb_model_opts o = tb_model_opts_default();
    char *key, *val;
    bool more = true;
    while (st == TB_OK && (st = tb_ini_next(&ini, &key, &val, &more)) == TB_OK && more) {
        if (strcmp(ini.section, "model") == 0) st = model_key(&ini, key, val, &o);
        else if (strcmp(ini.section, "extension") == 0) st = extension_key(&ini, key, val, &o.fx);
        else st = tb_robot_read_key(&r, &ini, key, val);
    }
    if (st == TB_OK && ini.nkeys == 0) st = tb_fail(TB_ERR_INPUT, "%s:%d: no parameters (empty file?)", path, ini.lineno);
    // The checks tb_model_init() makes, here with the file's name.
    if (st == TB_OK) {
        tb_model m;
        tb_pattern pat = {.bias_rad = 0, .amp_rad = 0.3, .freq_hz = 1};
        if (tb_model_init(&m, &r, &pat, &o)) {
            char why[512];
            snprintf(why, sizeof why, "%s", tb_last_error());
            st = tb_fail(TB_ERR_INPUT, "%s: %s", path, why);
        }
    }
    tb_ini_close(&ini);
    if (st == TB_OK) {
        *robot = r;
        *opts = o;
    }
    return st;
}

void tb_model_file_write(FILE *f, const tb_robot *robot, const tb_model_opts *opts)
{
    const tb_effects *e = &opts->fx, none = tb_effects_none();
    tb_robot_write(f, robot);
    fprintf(f, "\n[model]\n");
    fprintf(f, "drag = %s ; fixed (Sec 3.2) or adapted (29)-(30)\n", opts->drag == TB_DRAG_ADAPTED ? "adapted" : "fixed");
    fprintf(f, "lift = %s ; beta (20) or bias (31)\n", opts->lift == TB_LIFT_BIAS ? "bias" : "beta");
    fprintf(f, "body_motion = %s ; tail force (13), or (27) without the body motion\n", opts->body_motion ? "true" : "false");
    fprintf(f, "\n[extension]\n");
    if (e->current_vx_mps != 0 || e->current_vy_mps != 0)
        fprintf(f, "current = %.10g,%.10g ; uniform water current, pool frame, m/s\n", e->current_vx_mps, e->current_vy_mps);
    if (e->servo_tau_s != none.servo_tau_s) fprintf(f, "servo_tau = %.10g ; first-order servo lag, s\n", e->servo_tau_s);
    if (e->bias_offset_rad != none.bias_offset_rad)
        fprintf(f, "bias_offset_deg = %.10g ; servo zero offset added to the bias, deg\n", e->bias_offset_rad * 180 / M_PI);
    if (e->aoa_cd1 != none.aoa_cd1 || e->aoa_kd1_kgm2 != none.aoa_kd1_kgm2)
        fprintf(f, "aoa_drag = %.10g,%.10g ; C_D += CD1 a0^2, K_D += KD1 |a0| (kg m^2/rad)\n", e->aoa_cd1, e->aoa_kd1_kgm2);
    if (e->linear_drag_nspm != none.linear_drag_nspm)
        fprintf(f, "linear_drag = %.10g ; added linear surge damping, N s/m\n", e->linear_drag_nspm);
    if (e->flex_gain != none.flex_gain || e->flex_lag_rad != none.flex_lag_rad)
        fprintf(f, "tail_flex = %.10g,%.10g ; tail amplitude gain, phase lag (rad)\n", e->flex_gain, e->flex_lag_rad);
    if (e->timebase_scale != none.timebase_scale)
        fprintf(f, "timebase = %.10g ; true time / recorded time\n", e->timebase_scale);
    for (int k = 0; k < e->nterms; k++) {
        char t[TB_TERM_TEXT_MAX];
        fprintf(f, "term = %s=%.10g ; N or N m per unit of the term\n", tb_term_format(&e->term[k], t, sizeof t),
                e->term[k].coef);
    }
    for (int k = 0; k < e->nlaws; k++)
        fprintf(f, "law = %s~%s=%.10g ; the coefficient above plus C1 times the pattern's %s (rad, or Hz)\n",
                tb_law_coef_name(e->law[k].coef), tb_law_factor_name(e->law[k].factor), e->law[k].c1,
                tb_law_factor_name(e->law[k].factor));
}
