// The paper's dynamic model (Section 2), in one place.
//
// State y = [X, Y, psi, u, v, r] (+ alpha with the servo lag).
// Body:   (5)-(7)  m1 du/dt =  m2 v r + Fx
//                  m2 dv/dt = -m1 u r + Fy
//                  J3 dr/dt = (m1 - m2) u v + Mz
// Tail:   (8)-(18) Lighthill's large-amplitude elongated-body theory for a
//         rigid tail of length L hinged at A, a distance c behind C.
// Body hydrodynamics: (19)-(24); tail beat (25); variants (27), (29)-(31).
// Open-library terms (docs/formats.md): coef * monomial in (u, v, r, alpha,
// alphadot), added to the right-hand side of (5), (6) or (7).
//
// Frames: body x forward, y to the left; the tail lies along
//   m = (-cos a, -sin a)  (from the joint to the tip, "m-hat"),
//   n = ( sin a, -cos a)  (m turned by +90 deg, "n-hat"),
// so a point at distance tau along the tail has r_Ctau = -c x + tau m (18).
//
// Velocity of that point (13): V = V_C - r c y + (adot + r) tau n, whose
// components are V_perp = a + w tau and V_par = b with
//   a = u sin(al) - v cos(al) + r c cos(al),  b = -u cos(al) - v sin(al) + r c sin(al),
//   w = adot + r  (rate at which the tail turns in the pool frame).
// The derivative in (8) is taken in the pool frame, where n turns at w:
//   d(V_perp n)/dt = dV_perp/dt n - w V_perp m,
// so the force density has a component along the tail as well as across it.
// For the rigid tail the integrals over tau have closed forms (no quadrature).
//
// The tail force depends on du/dt, dv/dt, dr/dt through dV_perp/dt; those terms
// form a symmetric added-mass matrix A that is moved to the left-hand side:
//   (diag(m1, m2, J3) + A) qdot = body terms + tail terms without accelerations.
#include "tailbeat/model.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

tb_pattern tb_pattern_deg(double bias_deg, double amp_deg, double freq_hz)
{
    tb_pattern p = {bias_deg * M_PI / 180, amp_deg * M_PI / 180, freq_hz, 0};
    return p;
}

tb_status tb_pattern_validate(const tb_pattern *p)
{
    if (!isfinite(p->bias_rad) || !isfinite(p->amp_rad) || !isfinite(p->freq_hz) || !isfinite(p->phase_rad))
        return tb_fail(TB_ERR_INPUT, "pattern: bias, amplitude, frequency and phase must be finite numbers");
    if (!(p->freq_hz > 0) || p->freq_hz > 20)
        return tb_fail(TB_ERR_INPUT, "pattern: frequency must be in (0, 20] Hz, got %g", p->freq_hz);
    if (p->amp_rad < 0)
        return tb_fail(TB_ERR_INPUT, "pattern: amplitude must be >= 0, got %g deg", p->amp_rad * 180 / M_PI);
    if (fabs(p->bias_rad) + p->amp_rad >= M_PI / 2)
        return tb_fail(TB_ERR_INPUT, "pattern: |bias| + amplitude must stay below 90 deg, got %g + %g deg",
                       fabs(p->bias_rad) * 180 / M_PI, p->amp_rad * 180 / M_PI);
    return TB_OK;
}

tb_effects tb_effects_none(void)
{
    tb_effects e;
    memset(&e, 0, sizeof e);
    e.flex_gain = 1;
    e.timebase_scale = 1;
    return e;
}

static const char *const LAW_COEF[TB_LAW_NCOEF] = {"cd", "kd", "cl_beta", "tail_depth"};
static const char *const LAW_FACTOR[TB_LAW_NFACTOR] = {"abs(bias)", "bias^2", "amp", "amp^2", "freq"};

const char *tb_law_coef_name(int coef) { return coef >= 0 && coef < TB_LAW_NCOEF ? LAW_COEF[coef] : "?"; }

const char *tb_law_factor_name(int factor) { return factor >= 0 && factor < TB_LAW_NFACTOR ? LAW_FACTOR[factor] : "?"; }

bool tb_law_lookup(const char *coef, size_t ncoef, const char *factor, size_t nfactor, int *c, int *f)
{
    *c = *f = -1;
    for (int i = 0; i < TB_LAW_NCOEF; i++)
        if (strlen(LAW_COEF[i]) == ncoef && strncmp(coef, LAW_COEF[i], ncoef) == 0) *c = i;
    for (int i = 0; i < TB_LAW_NFACTOR; i++)
        if (strlen(LAW_FACTOR[i]) == nfactor && strncmp(factor, LAW_FACTOR[i], nfactor) == 0) *f = i;
    return *c >= 0 && *f >= 0;
}

double tb_law_g(tb_law_factor factor, const tb_pattern *pat)
{
    switch (factor) {
    case TB_LAW_ABS_BIAS: return fabs(pat->bias_rad);
    case TB_LAW_BIAS2: return pat->bias_rad * pat->bias_rad;
    case TB_LAW_AMP: return pat->amp_rad;
    case TB_LAW_AMP2: return pat->amp_rad * pat->amp_rad;
    case TB_LAW_FREQ: return pat->freq_hz;
    default: return 0;
    }
}

tb_model_opts tb_model_opts_default(void)
{
    tb_model_opts o = {.drag = TB_DRAG_FIXED, .lift = TB_LIFT_BETA, .body_motion = true, .servo_periodic = false};
    o.fx = tb_effects_none();
    return o;
}

double tb_term_eval(const tb_term *t, const double x[TB_TERM_NVAR])
{
    double p = 1;
    for (int i = 0; i < TB_TERM_NVAR; i++) {
        int n = t->pow[i];
        if ((t->absmask >> i) & 1) {
            p *= fabs(x[i]);
            n--;
        }
        for (; n > 0; n--) p *= x[i];
    }
    return p;
}

static tb_status validate_terms(const tb_effects *e)
{
    if (e->nterms < 0 || e->nterms > TB_MAX_TERMS)
        return tb_fail(TB_ERR_INPUT, "effects: %d library terms (at most %d)", e->nterms, TB_MAX_TERMS);
    for (int k = 0; k < e->nterms; k++) {
        const tb_term *t = &e->term[k];
        if (t->eq < TB_EQ_SURGE || t->eq > TB_EQ_YAW) return tb_fail(TB_ERR_INPUT, "effects: term %d has no equation", k + 1);
        if (!isfinite(t->coef)) return tb_fail(TB_ERR_INPUT, "effects: term %d has a coefficient that is not finite", k + 1);
        for (int i = 0; i < TB_TERM_NVAR; i++)
            if (((t->absmask >> i) & 1) && (i > 2 || t->pow[i] < 1))
                return tb_fail(TB_ERR_INPUT, "effects: term %d has abs() of a variable it does not contain", k + 1);
        if (t->absmask >> 3) return tb_fail(TB_ERR_INPUT, "effects: term %d: only u, v, r may appear as abs()", k + 1);
    }
    return TB_OK;
}

static tb_status validate_effects(const tb_effects *e)
{
    const double v[] = {e->current_vx_mps, e->current_vy_mps, e->servo_tau_s, e->bias_offset_rad, e->aoa_cd1,
                        e->aoa_kd1_kgm2, e->linear_drag_nspm, e->flex_gain, e->flex_lag_rad, e->timebase_scale};
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++)
        if (!isfinite(v[i])) return tb_fail(TB_ERR_INPUT, "effects: every parameter must be finite");
    if (e->servo_tau_s < 0) return tb_fail(TB_ERR_INPUT, "effects: servo tau must be >= 0, got %g", e->servo_tau_s);
    if (e->linear_drag_nspm < 0) return tb_fail(TB_ERR_INPUT, "effects: linear drag b must be >= 0, got %g", e->linear_drag_nspm);
    if (!(e->flex_gain > 0)) return tb_fail(TB_ERR_INPUT, "effects: tail flex gain must be > 0, got %g", e->flex_gain);
    if (!(e->timebase_scale > 0)) return tb_fail(TB_ERR_INPUT, "effects: timebase scale must be > 0, got %g", e->timebase_scale);
    if (e->nlaws < 0 || e->nlaws > TB_MAX_LAWS) return tb_fail(TB_ERR_INPUT, "effects: %d coefficient laws (at most %d)", e->nlaws, TB_MAX_LAWS);
    for (int k = 0; k < e->nlaws; k++) {
        const tb_law *l = &e->law[k];
        if ((int)l->coef < 0 || l->coef >= TB_LAW_NCOEF || (int)l->factor < 0 || l->factor >= TB_LAW_NFACTOR || !isfinite(l->c1))
            return tb_fail(TB_ERR_INPUT, "effects: coefficient law %d has no coefficient, factor or finite slope", k + 1);
    }
    return validate_terms(e);
}

tb_status tb_model_init(tb_model *m, const tb_robot *rb, const tb_pattern *pat, const tb_model_opts *opts)
{
    tb_status st = tb_robot_validate(rb, "robot");
    if (st) return st;
    if ((st = tb_pattern_validate(pat))) return st;
    tb_model_opts o = opts ? *opts : tb_model_opts_default();
    if ((st = validate_effects(&o.fx))) return st;
    memset(m, 0, sizeof *m);
    m->pat = *pat;
    m->opts = o;
    m->nstate = o.fx.servo_tau_s > 0 && !o.servo_periodic ? 7 : 6;
    m->m1 = rb->mass_kg + rb->added_mass_x_kg;
    m->m2 = rb->mass_kg + rb->added_mass_y_kg;
    m->J3 = rb->inertia_kgm2 + rb->added_inertia_kgm2;
    m->mt = 0.25 * M_PI * rb->rho_kgm3 * rb->tail_depth_m * rb->tail_depth_m;
    m->tail_d = rb->tail_depth_m;
    m->rho = rb->rho_kgm3;
    m->L = rb->tail_length_m;
    m->c = rb->c_m;
    m->qS = 0.5 * rb->rho_kgm3 * rb->area_m2;
    m->alpha0_eff = pat->bias_rad + o.fx.bias_offset_rad;
    double a0 = fabs(m->alpha0_eff);
    // Lift and the coefficients identified with it (Secs 3.2, 4.1, 4.2).
    if (o.lift == TB_LIFT_BETA) {
        m->cl = rb->cl_beta;
        if (o.drag == TB_DRAG_FIXED) {
            m->cd = rb->cd;
            m->kd = rb->kd_kgm2;
        } else { // (29)-(30); |alpha0| so that left and right turns are alike
            m->cd = rb->cd0 + rb->cd1 * a0 * a0;
            m->kd = rb->kd0_kgm2 + rb->kd1_kgm2 * a0;
        }
    } else {
        m->cl = rb->cl_bias;
        if (o.drag == TB_DRAG_FIXED) {
            m->cd = rb->cd_bias;
            m->kd = rb->kd_bias_kgm2;
        } else {
            if (isnan(rb->cd0_bias) || isnan(rb->cd1_bias) || isnan(rb->kd0_bias_kgm2) || isnan(rb->kd1_bias_kgm2))
                return tb_fail(TB_ERR_INPUT, "robot: adapted drag with lift (31) needs [bias_lift] cd0, cd1, kd0, kd1 "
                                             "(the paper does not print them: identify them first)");
            m->cd = rb->cd0_bias + rb->cd1_bias * a0 * a0;
            m->kd = rb->kd0_bias_kgm2 + rb->kd1_bias_kgm2 * a0;
        }
    }
    // aoa_drag effect: drag that grows with |bias| on top of the model's law.
    m->cd += o.fx.aoa_cd1 * a0 * a0;
    m->kd += o.fx.aoa_kd1_kgm2 * a0;
    // Coefficient laws in the commanded pattern.
    for (int k = 0; k < o.fx.nlaws; k++) {
        const tb_law *l = &o.fx.law[k];
        const double d = l->c1 * tb_law_g(l->factor, pat);
        if (l->coef == TB_LAW_CD) m->cd += d;
        else if (l->coef == TB_LAW_KD) m->kd += d;
        else if (l->coef == TB_LAW_CL) m->cl += d;
        else {
            m->tail_d += d;
            m->mt = 0.25 * M_PI * m->rho * m->tail_d * m->tail_d;
        }
    }
    if (!(m->tail_d > 0) && o.fx.nlaws > 0)
        return tb_fail(TB_ERR_INPUT, "model: a coefficient law makes the tail depth %g m at this pattern", m->tail_d);
    if (o.drag_floor) {
        m->cd = fmax(m->cd, 0.0);
        m->kd = fmax(m->kd, 0.0);
    }
    if (m->cd < 0 || m->kd < 0)
        return tb_fail(TB_ERR_INPUT, "model: drag coefficients became negative (C_D %g, K_D %g)", m->cd, m->kd);
    return TB_OK;
}

// sin and cos of x, remembered per thread for the last x of each slot
// (compared bit for bit, so the values are exactly sin's and cos's). In a
// sensitivity right-hand side the models at p + h of every column but the
// phase's share the tail's phase and angle, and sincos took a tenth of
// discover's time.
enum { SC_PHASE, SC_ANGLE, SC_SLOTS };
static void sincos_last(int slot, double x, double *s, double *c)
{
    static _Thread_local struct { uint64_t bits; double s, c; bool set; } last[SC_SLOTS];
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    if (!last[slot].set || last[slot].bits != b) {
        last[slot].bits = b;
        last[slot].s = sin(x);
        last[slot].c = cos(x);
        last[slot].set = true;
    }
    *s = last[slot].s;
    *c = last[slot].c;
}

void tb_model_tail_cmd(const tb_model *m, double t, double a[3])
{
    const tb_effects *e = &m->opts.fx;
    double w = 2 * M_PI * m->pat.freq_hz, A = m->pat.amp_rad * e->flex_gain;
    double ph = w * t + m->pat.phase_rad - e->flex_lag_rad, s, c;
    sincos_last(SC_PHASE, ph, &s, &c);
    a[0] = m->alpha0_eff + A * s;  // (25)
    a[1] = A * w * c;
    a[2] = -A * w * w * s;
}

double tb_model_tail_periodic(const tb_model *m, double t)
{
    const tb_effects *e = &m->opts.fx;
    double w = 2 * M_PI * m->pat.freq_hz, A = m->pat.amp_rad * e->flex_gain;
    double wt = w * e->servo_tau_s;
    // First-order lag tau adot = cmd - alpha on a sinusoid: gain 1/sqrt(1+(w tau)^2), delay atan(w tau).
    return m->alpha0_eff + A / sqrt(1 + wt * wt) * sin(w * t + m->pat.phase_rad - e->flex_lag_rad - atan(wt));
}

// The servo's periodic response in closed form: angle, rate, acceleration.
static void tail_periodic3(const tb_model *m, double t, double k[3])
{
    const tb_effects *e = &m->opts.fx;
    double w = 2 * M_PI * m->pat.freq_hz, wt = w * e->servo_tau_s;
    double G = m->pat.amp_rad * e->flex_gain / sqrt(1 + wt * wt);
    double ph = w * t + m->pat.phase_rad - e->flex_lag_rad - atan(wt), s = sin(ph), c = cos(ph);
    k[0] = m->alpha0_eff + G * s;
    k[1] = G * w * c;
    k[2] = -G * w * w * s;
    if (m->opts.servo_from_rest && t >= 0) {
        // The homogeneous part of tau adot = cmd - alpha from alpha(0) =
        // cmd(0): the periodic response plus (cmd(0) - P(0)) exp(-t/tau).
        double tau = e->servo_tau_s, A = m->pat.amp_rad * e->flex_gain;
        double p0 = G * sin(m->pat.phase_rad - e->flex_lag_rad - atan(wt));
        double c0 = A * sin(m->pat.phase_rad - e->flex_lag_rad);
        double d = (c0 - p0) * exp(-t / tau);
        k[0] += d;
        k[1] -= d / tau;
        k[2] += d / (tau * tau);
    }
}

// Tail angle, rate and acceleration actually realised: the command, or the
// first-order servo response tau adot = cmd - alpha.
static void tail_kinematics(const tb_model *m, double t, const double *y, double k[3])
{
    if (m->opts.servo_periodic && m->opts.fx.servo_tau_s > 0) {
        tail_periodic3(m, t, k);
        return;
    }
    double cmd[3];
    tb_model_tail_cmd(m, t, cmd);
    if (m->nstate == 7) {
        double tau = m->opts.fx.servo_tau_s;
        k[0] = y[6];
        k[1] = (cmd[0] - y[6]) / tau;
        k[2] = (cmd[1] - k[1]) / tau;
    } else {
        k[0] = cmd[0];
        k[1] = cmd[1];
        k[2] = cmd[2];
    }
}

// Solves the 3x3 symmetric system K x = b by Cramer's rule (K is positive
// definite: body inertia plus a positive semi-definite added mass).
static int solve3(const double K[3][3], const double b[3], double x[3])
{
    double c00 = K[1][1] * K[2][2] - K[1][2] * K[2][1];
    double c01 = K[1][2] * K[2][0] - K[1][0] * K[2][2];
    double c02 = K[1][0] * K[2][1] - K[1][1] * K[2][0];
    double det = K[0][0] * c00 + K[0][1] * c01 + K[0][2] * c02;
    if (!(fabs(det) > 0) || !isfinite(det)) return 1;
    double inv[3][3] = {
        {c00, K[0][2] * K[2][1] - K[0][1] * K[2][2], K[0][1] * K[1][2] - K[0][2] * K[1][1]},
        {c01, K[0][0] * K[2][2] - K[0][2] * K[2][0], K[0][2] * K[1][0] - K[0][0] * K[1][2]},
        {c02, K[0][1] * K[2][0] - K[0][0] * K[2][1], K[0][0] * K[1][1] - K[0][1] * K[1][0]},
    };
    for (int i = 0; i < 3; i++) x[i] = (inv[i][0] * b[0] + inv[i][1] * b[1] + inv[i][2] * b[2]) / det;
    return 0;
}

// The library terms' variables at state y with tail kinematics k (tb_term).
static void term_vars(const tb_model *m, const double *y, const double k[3], double x[TB_TERM_NVAR])
{
    x[0] = y[3];
    x[1] = y[4];
    x[2] = y[5];
    x[3] = k[0];
    x[4] = k[1];
    x[5] = m->pat.amp_rad;
}

void tb_model_term_vars(const tb_model *m, double t, const double *y, double x[TB_TERM_NVAR])
{
    double k[3];
    tail_kinematics(m, t, y, k);
    term_vars(m, y, k, x);
}

// Open-library terms and extra forces, per equation (5)-(7).
static void term_forces(const tb_model *m, const double x[TB_TERM_NVAR], const tb_model_extra *extra, double F[3])
{
    F[0] = F[1] = F[2] = 0;
    const tb_effects *e = &m->opts.fx;
    for (int k = 0; k < e->nterms; k++) F[e->term[k].eq] += e->term[k].coef * tb_term_eval(&e->term[k], x);
    if (extra)
        for (int i = 0; i < 3; i++) F[i] += extra->force[i];
}

int tb_model_rhs(const tb_model *m, double t, const double *y, double *ydot, tb_forces *out)
{
    return tb_model_rhs_extra(m, t, y, NULL, ydot, out);
}

int tb_model_rhs_extra(const tb_model *m, double t, const double *y, const tb_model_extra *extra, double *ydot,
                       tb_forces *out)
{
    for (int i = 0; i < m->nstate; i++)
        if (!isfinite(y[i])) return 1;
    const double psi = y[2], u = y[3], v = y[4], r = y[5];
    const double L = m->L, c = m->c, mt = m->mt;
    double k[3];
    tail_kinematics(m, t, y, k);
    const double al = k[0], ad = k[1], add = k[2];
    double s, co;
    sincos_last(SC_ANGLE, al, &s, &co);

    // Tail-point velocity components (13), or (27) without body motion.
    double a, b, w, g[3];
    const int body = m->opts.body_motion;
    if (body) {
        a = u * s - v * co + r * c * co;
        b = -u * co - v * s + r * c * s;
        w = ad + r;
        g[0] = s; g[1] = -co; g[2] = c * co; // dV_perp/dt = g . qdot + a_dot0
    } else {
        a = 0; b = 0; w = ad;
        g[0] = g[1] = g[2] = 0;
    }
    const double adot0 = -ad * b;            // part of da/dt without accelerations
    const double L2 = L * L, L3 = L2 * L;
    // (14)-(15) without the acceleration terms.
    const double F_am = mt * w * (a * L + 0.5 * w * L2);
    const double F_an0 = -mt * (adot0 * L + 0.5 * add * L2);
    const double N0 = -mt * (adot0 * 0.5 * L2 + add * L3 / 3); // int tau f_n dtau
    // (9): concentrated force at the tip.
    const double VLp = a + w * L;
    const double F_c1 = -0.5 * mt * VLp * VLp;
    const double F_c2 = mt * VLp * b;
    // (16)-(18) without the acceleration terms.
    const double Q0[3] = {
        -(F_am + F_c1) * co + (F_an0 + F_c2) * s,
        -(F_am + F_c1) * s - (F_an0 + F_c2) * co,
        c * s * (F_am + F_c1) + c * co * (F_an0 + F_c2) + N0 + L * F_c2,
    };
    // Tail added mass A = mt [L g g' + L^2/2 (g e3' + e3 g') + L^3/3 e3 e3'].
    double e3[3] = {0, 0, body ? 1.0 : 0.0};
    double A[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            A[i][j] = mt * (L * g[i] * g[j] + 0.5 * L2 * (g[i] * e3[j] + e3[i] * g[j]) + L3 / 3 * e3[i] * e3[j]);

    // Body drag and lift (19)-(23), written without dividing by |V|:
    // cos(beta) = u/|V|, sin(beta) = v/|V|.
    const double V = sqrt(u * u + v * v);
    const double beta = V > 0 ? atan2(v, u) : 0.0;
    const double lift_angle = m->opts.lift == TB_LIFT_BETA ? beta : m->alpha0_eff;
    const double Fbx = m->qS * V * (-m->cd * u + m->cl * lift_angle * v) - m->opts.fx.linear_drag_nspm * u;
    const double Fby = m->qS * V * (-m->cd * v - m->cl * lift_angle * u);
    const double MD = -m->kd * r * fabs(r); // (21)

    double xv[TB_TERM_NVAR], FT[3];
    term_vars(m, y, k, xv);
    term_forces(m, xv, extra, FT);
    const double rhs[3] = {
        m->m2 * v * r + Fbx + Q0[0] + FT[0],          // (5)
        -m->m1 * u * r + Fby + Q0[1] + FT[1],         // (6)
        (m->m1 - m->m2) * u * v + MD + Q0[2] + FT[2], // (7)
    };
    double K[3][3] = {{m->m1 + A[0][0], A[0][1], A[0][2]},
                      {A[1][0], m->m2 + A[1][1], A[1][2]},
                      {A[2][0], A[2][1], m->J3 + A[2][2]}};
    double qd[3];
    if (solve3(K, rhs, qd)) return 1;

    // Kinematics; body-frame velocities are relative to the water.
    const double cp = cos(psi), sp = sin(psi);
    ydot[0] = cp * u - sp * v + m->opts.fx.current_vx_mps;
    ydot[1] = sp * u + cp * v + m->opts.fx.current_vy_mps;
    ydot[2] = r;
    ydot[3] = qd[0];
    ydot[4] = qd[1];
    ydot[5] = qd[2];
    if (m->nstate == 7) ydot[6] = ad;

    if (out) {
        out->alpha = al;
        out->alpha_dot = ad;
        out->beta = beta;
        double Q[3];
        for (int i = 0; i < 3; i++) Q[i] = Q0[i] - (A[i][0] * qd[0] + A[i][1] * qd[1] + A[i][2] * qd[2]);
        out->fhx = Q[0];
        out->fhy = Q[1];
        out->mhz = Q[2];
        out->fx = Q[0] + Fbx + FT[0];
        out->fy = Q[1] + Fby + FT[1];
        out->mz = Q[2] + MD + FT[2];
        for (int i = 0; i < 3; i++) out->vdot[i] = qd[i];
    }
    return 0;
}

double tb_model_energy(const tb_model *m, const double *y)
{
    return 0.5 * (m->m1 * y[3] * y[3] + m->m2 * y[4] * y[4] + m->J3 * y[5] * y[5]);
}
