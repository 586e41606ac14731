// The open library of terms: text form, the library itself, and adding a term
// to a model's effects. A term's value and force are in model.c, with the
// equations they enter.
#include "tailbeat/terms.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "csv.h"

static const char *const VAR[TB_TERM_NVAR] = {"u", "v", "r", "alpha", "alphadot", "amp"};
static const char *const EQ[3] = {"surge", "sway", "yaw"};

const char *tb_equation_name(tb_equation eq) { return eq >= TB_EQ_SURGE && eq <= TB_EQ_YAW ? EQ[eq] : "?"; }

tb_status tb_equation_parse(const char *s, tb_equation *out)
{
    for (int i = 0; i < 3; i++)
        if (strcmp(s, EQ[i]) == 0) {
            *out = (tb_equation)i;
            return TB_OK;
        }
    return tb_fail(TB_ERR_INPUT, "unknown equation '%s' (surge, sway or yaw)", s);
}

int tb_term_degree(const tb_term *t)
{
    int d = 0;
    for (int i = 0; i < TB_TERM_NVAR; i++) d += t->pow[i];
    return d;
}

// One factor ("v", "abs(r)") into *var and *isabs; false when unknown.
static bool factor(const char *f, size_t len, int *var, bool *isabs)
{
    for (int i = 0; i < TB_TERM_NVAR; i++)
        if (strlen(VAR[i]) == len && strncmp(f, VAR[i], len) == 0) {
            *var = i;
            *isabs = false;
            return true;
        }
    for (int i = 0; i < 3; i++) {
        char a[16];
        snprintf(a, sizeof a, "abs(%s)", VAR[i]);
        if (strlen(a) == len && strncmp(f, a, len) == 0) {
            *var = i;
            *isabs = true;
            return true;
        }
    }
    return false;
}

static const char FACTORS[] = "u, v, r, alpha, alphadot, amp, abs(u), abs(v), abs(r) joined by '*', or 1";

tb_status tb_term_parse_expr(tb_equation eq, const char *s, tb_term *out)
{
    tb_term t;
    memset(&t, 0, sizeof t);
    t.eq = eq;
    const char *p = s;
    while (*p == ' ') p++;
    size_t total = strlen(p);
    while (total > 0 && p[total - 1] == ' ') total--;
    if (total == 0) return tb_fail(TB_ERR_INPUT, "term '%s' is empty (%s)", s, FACTORS);
    if (total == 1 && p[0] == '1') {
        *out = t;
        return TB_OK;
    }
    int nf = 0;
    for (const char *q = p; q <= p + total;) {
        const char *e = memchr(q, '*', (size_t)(p + total - q));
        size_t len = e ? (size_t)(e - q) : (size_t)(p + total - q);
        const char *f = q;
        size_t flen = len;
        while (flen > 0 && *f == ' ') { f++; flen--; }
        while (flen > 0 && f[flen - 1] == ' ') flen--;
        int var;
        bool isabs;
        if (flen == 0) return tb_fail(TB_ERR_INPUT, "term '%s': empty factor %d (%s)", s, nf + 1, FACTORS);
        if (flen == 1 && f[0] == '1')
            return tb_fail(TB_ERR_INPUT, "term '%s': factor '1' is only a term on its own (the constant)", s);
        if (!factor(f, flen, &var, &isabs))
            return tb_fail(TB_ERR_INPUT, "term '%s': unknown factor '%.*s' (%s)", s, (int)flen, f, FACTORS);
        if (isabs && ((t.absmask >> var) & 1))
            return tb_fail(TB_ERR_INPUT, "term '%s': factor 'abs(%s)' appears twice (write %s*%s)", s, VAR[var], VAR[var],
                           VAR[var]);
        if (++nf > TB_TERM_MAX_DEGREE)
            return tb_fail(TB_ERR_INPUT, "term '%s': factor '%.*s' is one too many (at most %d factors)", s, (int)flen, f,
                           TB_TERM_MAX_DEGREE);
        t.pow[var]++;
        if (isabs) t.absmask |= (unsigned char)(1u << var);
        if (!e) break;
        q = e + 1;
    }
    *out = t;
    return TB_OK;
}

tb_status tb_term_parse(const char *s, tb_term *out)
{
    const char *colon = strchr(s, ':');
    if (!colon) return tb_fail(TB_ERR_INPUT, "term '%s': expected EQ:TERM[=COEF] with EQ surge, sway or yaw", s);
    char eqs[16];
    size_t elen = (size_t)(colon - s);
    if (elen >= sizeof eqs) elen = sizeof eqs - 1;
    memcpy(eqs, s, elen);
    eqs[elen] = '\0';
    tb_equation eq = TB_EQ_SURGE;
    if (tb_equation_parse(eqs, &eq)) return tb_fail(TB_ERR_INPUT, "term '%s': unknown equation '%s' (surge, sway or yaw)", s, eqs);
    char expr[256];
    const char *eqsign = strchr(colon + 1, '=');
    size_t xlen = eqsign ? (size_t)(eqsign - colon - 1) : strlen(colon + 1);
    if (xlen >= sizeof expr) return tb_fail(TB_ERR_INPUT, "term '%s' is too long", s);
    memcpy(expr, colon + 1, xlen);
    expr[xlen] = '\0';
    tb_status st = tb_term_parse_expr(eq, expr, out);
    if (st) return st;
    if (eqsign) {
        double c;
        if (!tb_parse_double(eqsign + 1, &c) || !isfinite(c))
            return tb_fail(TB_ERR_INPUT, "term '%s': coefficient '%s' is not a finite number%s", s, eqsign + 1,
                           tb_number_note(eqsign + 1));
        out->coef = c;
    }
    return TB_OK;
}

char *tb_term_format_expr(const tb_term *t, char *buf, size_t cap)
{
    size_t n = 0;
    buf[0] = '\0';
    if (tb_term_degree(t) == 0) {
        snprintf(buf, cap, "1");
        return buf;
    }
    // Plain factors in the order u, v, r, alpha, alphadot, amp, then abs(u), abs(v), abs(r).
    for (int i = 0; i < TB_TERM_NVAR; i++)
        for (int k = 0; k < t->pow[i] - ((t->absmask >> i) & 1); k++)
            n += (size_t)snprintf(buf + (n < cap ? n : cap), n < cap ? cap - n : 0, "%s%s", n ? "*" : "", VAR[i]);
    for (int i = 0; i < 3; i++)
        if ((t->absmask >> i) & 1)
            n += (size_t)snprintf(buf + (n < cap ? n : cap), n < cap ? cap - n : 0, "%sabs(%s)", n ? "*" : "", VAR[i]);
    return buf;
}

char *tb_term_format(const tb_term *t, char *buf, size_t cap)
{
    char e[TB_TERM_TEXT_MAX];
    snprintf(buf, cap, "%s:%s", tb_equation_name(t->eq), tb_term_format_expr(t, e, sizeof e));
    return buf;
}

bool tb_term_same(const tb_term *a, const tb_term *b)
{
    return a->eq == b->eq && a->absmask == b->absmask && memcmp(a->pow, b->pow, sizeof a->pow) == 0;
}

int tb_term_library(tb_term *lib, int cap)
{
    int n = 0;
    for (int eq = 0; eq < 3; eq++) {
        tb_term t;
        memset(&t, 0, sizeof t);
        t.eq = (tb_equation)eq;
        if (n < cap) lib[n] = t;
        n++;
        for (int i = 0; i < TB_TERM_NSTATEVAR; i++) { // degree 1
            tb_term a = t;
            a.pow[i] = 1;
            if (n < cap) lib[n] = a;
            n++;
        }
        for (int i = 0; i < TB_TERM_NSTATEVAR; i++) // degree 2
            for (int j = i; j < TB_TERM_NSTATEVAR; j++) {
                tb_term a = t;
                a.pow[i]++;
                a.pow[j]++;
                if (n < cap) lib[n] = a;
                n++;
            }
        for (int i = 0; i < 3; i++) { // u|u|, v|v|, r|r|
            tb_term a = t;
            a.pow[i] = 2;
            a.absmask = (unsigned char)(1u << i);
            if (n < cap) lib[n] = a;
            n++;
        }
    }
    return n;
}

tb_status tb_term_parse_list(const char *s, tb_term *lib, int cap, int *n)
{
    *n = 0;
    if (!s || !*s) return tb_fail(TB_ERR_INPUT, "empty list of terms");
    const char *p = s;
    for (;;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        char item[256];
        if (len == 0) return tb_fail(TB_ERR_INPUT, "list of terms '%s': empty item %d", s, *n + 1);
        if (len >= sizeof item) return tb_fail(TB_ERR_INPUT, "list of terms '%s': item %d is too long", s, *n + 1);
        if (*n == cap) return tb_fail(TB_ERR_INPUT, "list of terms '%s': more than %d terms", s, cap);
        memcpy(item, p, len);
        item[len] = '\0';
        tb_status st = tb_term_parse(item, &lib[*n]);
        if (st) return st;
        (*n)++;
        if (!e) return TB_OK;
        p = e + 1;
    }
}

tb_status tb_term_library_spec(const char *spec, tb_term *lib, int cap, int *n)
{
    *n = 0;
    const bool extend = spec && spec[0] == '+';
    if (extend) {
        if (cap < TB_TERM_LIBRARY_SIZE) return tb_fail(TB_ERR_INPUT, "library of terms: room for %d terms only", cap);
        *n = tb_term_library(lib, cap);
        spec++;
    }
    int m = 0;
    tb_status st = tb_term_parse_list(spec, lib + *n, cap - *n, &m);
    if (st) return st;
    int out = *n; // duplicates dropped, the first kept
    for (int i = *n; i < *n + m; i++) {
        bool dup = false;
        for (int j = 0; j < out && !dup; j++) dup = tb_term_same(&lib[j], &lib[i]);
        if (!dup) lib[out++] = lib[i];
    }
    for (int i = 0; i < out; i++) lib[i].coef = 0;
    *n = out;
    return TB_OK;
}

tb_status tb_effects_add_term(tb_effects *fx, const tb_term *t)
{
    for (int k = 0; k < fx->nterms; k++)
        if (tb_term_same(&fx->term[k], t)) {
            fx->term[k].coef += t->coef;
            return TB_OK;
        }
    if (fx->nterms >= TB_MAX_TERMS) {
        char b[TB_TERM_TEXT_MAX];
        return tb_fail(TB_ERR_INPUT, "term '%s': at most %d library terms in one model", tb_term_format(t, b, sizeof b),
                       TB_MAX_TERMS);
    }
    fx->term[fx->nterms++] = *t;
    return TB_OK;
}

char *tb_term_words(const tb_term *t, char *buf, size_t cap)
{
    if (tb_term_degree(t) == 0) {
        snprintf(buf, cap, "a constant");
        return buf;
    }
    size_t n = 0;
    for (int i = 0; i < TB_TERM_NVAR; i++) {
        int plain = t->pow[i] - ((t->absmask >> i) & 1);
        if (plain == 0 && !((t->absmask >> i) & 1)) continue;
        const char *sep = n ? " " : "";
        if (plain == 1 && ((t->absmask >> i) & 1)) n += (size_t)snprintf(buf + n, cap > n ? cap - n : 0, "%s%s|%s|", sep, VAR[i], VAR[i]);
        else if ((t->absmask >> i) & 1) n += (size_t)snprintf(buf + n, cap > n ? cap - n : 0, "%s|%s|", sep, VAR[i]);
        else if (plain == 1) n += (size_t)snprintf(buf + n, cap > n ? cap - n : 0, "%s%s", sep, VAR[i]);
        else n += (size_t)snprintf(buf + n, cap > n ? cap - n : 0, "%s%s^%d", sep, VAR[i], plain);
        if (n >= cap) break;
    }
    return buf;
}

// The physical reading of a term's form in its equation.
static const char *reading(const tb_term *t, double coef)
{
    char e[TB_TERM_TEXT_MAX];
    tb_term_format_expr(t, e, sizeof e);
    const bool tail = t->pow[3] || t->pow[4];
    const bool neg = coef < 0;
    if (t->pow[5]) // (a constant of each trial)
        return t->eq == TB_EQ_SURGE ? "a surge force that changes with the commanded tail-beat amplitude: a drag or thrust coefficient depends on it"
               : t->eq == TB_EQ_SWAY ? "a side force that changes with the commanded tail-beat amplitude: a lift or sway drag coefficient depends on it"
                                     : "a moment that changes with the commanded tail-beat amplitude: the drag moment or the tail's moment depends on it";
    switch (t->eq) {
    case TB_EQ_SURGE:
        if (!strcmp(e, "1")) return neg ? "a steady brake that does not depend on speed (a tether, a cable, the floor)"
                                        : "a steady forward push: thrust the tail model leaves out, or a slope";
        if (!strcmp(e, "u")) return neg ? "linear surge damping, skin friction at low Reynolds number that the quadratic drag (19) misses"
                                        : "a thrust that grows in proportion to the speed";
        if (!strcmp(e, "u*abs(u)") || !strcmp(e, "u*u"))
            return "the drag grows with speed differently forward than sideways: one C_D does not fit both";
        if (!strcmp(e, "v*r")) return "the sway-yaw coupling m2 v r of (5) is off: the sway added mass differs from the robot's";
        if (!strcmp(e, "v*v") || !strcmp(e, "v*abs(v)")) return "sideways motion costs speed (cross-flow drag)";
        if (!strcmp(e, "r*r") || !strcmp(e, "r*abs(r)")) return "turning costs speed (drag from the yaw rate)";
        if (tail) return "a thrust tied to the tail's motion: the tail's force (16) is off";
        break;
    case TB_EQ_SWAY:
        if (!strcmp(e, "1")) return "a steady sideways force: a cross current or an asymmetric hull";
        if (!strcmp(e, "v")) return neg ? "linear sway damping that the quadratic drag (19) misses" : "a sideways force that feeds the sideslip";
        if (!strcmp(e, "v*abs(v)") || !strcmp(e, "v*v")) return "quadratic cross-flow drag that (19)-(20) miss";
        if (!strcmp(e, "u*v")) return "a lift-like force from speed and sideslip: lift (20) is not linear in the angle of attack as fitted";
        if (!strcmp(e, "u*r")) return "the surge-yaw coupling -m1 u r of (6) is off: the surge added mass differs from the robot's";
        if (!strcmp(e, "u") || !strcmp(e, "u*u") || !strcmp(e, "u*abs(u)"))
            return "a side force that grows with speed: an asymmetric hull or a bent tail";
        if (t->pow[3]) return "a lift-like side force from the tail angle, which the elongated-body theory leaves out";
        if (t->pow[4]) return "a side force from the tail's rate: the tail's reactive force (17) is off";
        break;
    case TB_EQ_YAW:
        if (!strcmp(e, "1")) return "a constant moment: a bias or an asymmetry (servo zero offset, bent body or tail)";
        if (!strcmp(e, "r")) return neg ? "linear yaw damping that the quadratic drag moment (21) misses" : "a moment that feeds the turn";
        if (!strcmp(e, "r*abs(r)") || !strcmp(e, "r*r")) return "the drag moment (21) does not grow with the yaw rate as fitted";
        if (!strcmp(e, "u*v")) return "the Munk moment (m1 - m2) u v of (7) is off: the added masses differ from the robot's";
        if (!strcmp(e, "u") || !strcmp(e, "u*u") || !strcmp(e, "u*abs(u)"))
            return "a moment that grows with speed: a hull asymmetry that turns the robot as it swims";
        if (t->pow[3]) return "a steering moment from the tail angle beyond the tail's moment (18): a tail or servo asymmetry";
        if (t->pow[4]) return "a moment from the tail's rate: the tail's reactive moment (18) is off";
        break;
    }
    return "a cause that none of the listed effects describes";
}

// The base model's force in the term's equation at x (signed): body drag
// (19) for surge, lift and sway drag (19)-(20) for sway, drag moment (21).
static double base_force(const tb_model *m, tb_equation eq, const double *x)
{
    const double u = x[0], v = x[1], r = x[2], V = sqrt(u * u + v * v);
    const double beta = V > 0 ? atan2(v, u) : 0;
    const double la = m->opts.lift == TB_LIFT_BETA ? beta : m->alpha0_eff;
    if (eq == TB_EQ_SURGE) return -m->qS * V * m->cd * u;
    if (eq == TB_EQ_SWAY) return m->qS * V * (-m->cd * v - m->cl * la * u);
    return -m->kd * r * fabs(r);
}

char *tb_term_meaning(const tb_term *t, double coef, const tb_model *m, int nstates, const double *x, char *buf,
                      size_t cap)
{
    static const char *const WHAT[3] = {"surge force", "sway force", "yaw moment"};
    static const char *const REF[3] = {"the body drag", "the lift and sway drag", "the drag moment"};
    double ft2 = 0, fb2 = 0, dot = 0;
    for (int k = 0; k < nstates; k++) {
        double ft = coef * tb_term_eval(t, x + TB_TERM_NVAR * k), fb = base_force(m, t->eq, x + TB_TERM_NVAR * k);
        ft2 += ft * ft;
        fb2 += fb * fb;
        dot += ft * fb;
    }
    char w[TB_TERM_TEXT_MAX], size[160];
    tb_term_words(t, w, sizeof w);
    // Beside a base force that is nearly nil (a fitted C_D near 0) a
    // percentage says nothing: ten times and more read as a multiple.
    size[0] = '\0';
    if (nstates > 0 && fb2 > 0) {
        const double ratio = sqrt(ft2 / fb2);
        char amount[32];
        if (ratio < 10) snprintf(amount, sizeof amount, "%.0f %% of", 100 * ratio);
        else snprintf(amount, sizeof amount, "%.0f times", ratio);
        snprintf(size, sizeof size, ", %s %s and %s it", amount, REF[t->eq], dot >= 0 ? "adding to" : "opposing");
    }
    snprintf(buf, cap, "a %s %s %s%s: %s", WHAT[t->eq], tb_term_degree(t) ? "proportional to" : "that is", w, size,
             reading(t, coef));
    return buf;
}
