// Discovery's answer for a reader: effect parameters in convenient units,
// the effects in words, and the body equations (5)-(7) with the fitted terms
// (effect.h, terms.h). Machine-readable outputs stay in SI.
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "tailbeat/effect.h"
#include "tailbeat/fmt.h"
#include "tailbeat/terms.h"

// The reader's unit of parameter i of effect e and its factor from SI.
static const char *param_unit(tb_effect_id e, int i, double *k)
{
    *k = 1;
    switch (e) {
    case TB_EFFECT_CURRENT: *k = 1e3; return "mm/s";
    case TB_EFFECT_SERVO_LAG: *k = 1e3; return "ms";
    case TB_EFFECT_BIAS_OFFSET: *k = 180 / M_PI; return "deg";
    case TB_EFFECT_AOA_DRAG: return i == 0 ? "/rad\xc2\xb2" : "kg m\xc2\xb2/rad";
    case TB_EFFECT_LINEAR_DRAG: return "N s/m";
    case TB_EFFECT_TAIL_FLEX: if (i == 1) *k = 180 / M_PI; return i == 1 ? "deg" : "";
    default: return "";
    }
}

const char *tb_effect_param_text(tb_effect_id e, int i, double value, double se, char *buf, size_t cap)
{
    double k;
    const char *unit = param_unit(e, i, &k);
    return tb_fmt_value_se(buf, cap, value * k, se * k, unit);
}

const char *tb_effect_words(tb_effect_id e, const double *v, const double *se, char *buf, size_t cap)
{
    char a[96], b[96];
    int np = tb_effect_nparams(e);
    if (np > 0) tb_effect_param_text(e, 0, v[0], se ? se[0] : NAN, a, sizeof a);
    if (np > 1) tb_effect_param_text(e, 1, v[1], se ? se[1] : NAN, b, sizeof b);
    switch (e) {
    case TB_EFFECT_CURRENT: snprintf(buf, cap, "a uniform water current, vx = %s, vy = %s (pool frame)", a, b); break;
    case TB_EFFECT_SERVO_LAG: snprintf(buf, cap, "a first-order servo lag, tau = %s", a); break;
    case TB_EFFECT_BIAS_OFFSET: snprintf(buf, cap, "a servo zero offset added to the bias, delta = %s", a); break;
    case TB_EFFECT_AOA_DRAG:
        snprintf(buf, cap, "drag growing with the bias a0: C_D += cd1 a0\xc2\xb2, K_D += kd1 |a0|, cd1 = %s, kd1 = %s", a, b);
        break;
    case TB_EFFECT_LINEAR_DRAG: snprintf(buf, cap, "linear surge damping -b u added to (5), b = %s", a); break;
    case TB_EFFECT_TAIL_FLEX: snprintf(buf, cap, "a flexible tail: amplitude gain %s, phase lag %s", a, b); break;
    case TB_EFFECT_TIMEBASE: snprintf(buf, cap, "a clock error: true time = %s \xc3\x97 recorded time", a); break;
    default: snprintf(buf, cap, "no effect"); break;
    }
    return buf;
}

// "²", "³" or "^n" after a unit symbol.
static void power(char *buf, size_t cap, const char *sym, int n)
{
    static const char *const SUP[] = {"", "", "\xc2\xb2", "\xc2\xb3", "\xe2\x81\xb4"};
    size_t len = strlen(buf);
    if (n <= 0) return;
    if (n < 5) snprintf(buf + len, cap - len, "%s%s%s", len ? " " : "", sym, SUP[n]);
    else snprintf(buf + len, cap - len, "%s%s^%d", len ? " " : "", sym, n);
}

char *tb_term_coef_unit(const tb_term *t, char *buf, size_t cap)
{
    // N (or N m) per unit of the product: u, v in m/s; r, alphadot in rad/s; alpha, amp in rad.
    int a = t->pow[0] + t->pow[1], b = t->pow[2] + t->pow[4], c = t->pow[3] + t->pow[5];
    int m = (t->eq == TB_EQ_YAW ? 1 : 0) - a, s = a + b, rad = b + c;
    char num[64] = "N", den[64] = "";
    power(num, sizeof num, "m", m);
    power(num, sizeof num, "s", s);
    power(den, sizeof den, "m", -m);
    power(den, sizeof den, "rad", rad);
    bool two = strchr(den, ' ') != NULL;
    if (den[0]) snprintf(buf, cap, "%s/%s%s%s", num, two ? "(" : "", den, two ? ")" : "");
    else snprintf(buf, cap, "%s", num);
    return buf;
}

char *tb_term_equation(tb_equation eq, const tb_term *terms, const double *se, int n, char *buf, size_t cap)
{
    static const char *const LHS[] = {"m1 du/dt", "m2 dv/dt", "J3 dr/dt"};
    static const char *const RHS[] = {"(5)", "(6)", "(7)"};
    int e = eq >= TB_EQ_SURGE && eq <= TB_EQ_YAW ? (int)eq : 0;
    snprintf(buf, cap, "%s = %s", LHS[e], RHS[e]);
    for (int k = 0; k < n; k++) {
        const tb_term *t = &terms[k];
        if (t->eq != eq) continue;
        char num[128], unit[64], expr[64];
        tb_fmt_value_se(num, sizeof num, fabs(t->coef), se ? fabs(se[k]) : NAN, NULL);
        tb_term_coef_unit(t, unit, sizeof unit);
        tb_term_format_expr(t, expr, sizeof expr);
        bool one = strcmp(expr, "1") == 0;
        size_t len = strlen(buf);
        snprintf(buf + len, cap - len, " %s %s %s%s%s", t->coef < 0 ? "-" : "+", num, unit, one ? "" : " \xc2\xb7 ",
                 one ? "" : expr);
    }
    return buf;
}
