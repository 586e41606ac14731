// The physical ranges of the listed effects (docs/formats.md): a fit that
// ends outside the range a real robot's effect can have, or on its edge, is
// some other force with the effect's shape, and is not named as the effect.
#include "harness.h"
#include "effects.h"

// Effect e with parameters (a, b) on the paper's coefficients: physical?
static bool phys_is(tb_effect_id e, double a, double b, double speed_mps, double bias_max_deg)
{
    dz_params p = {.cd = 0.2, .kd = 1e-3, .cl = 5.5, .fx = tb_effects_none()};
    double v[TB_EFFECT_MAX_PARAMS] = {a, b};
    tb_effect_set(e, v, &p.fx);
    dz_phys_context ctx = {.speed_mps = speed_mps, .bias_max_rad = bias_max_deg * M_PI / 180};
    char why[200];
    bool ok = dz_effect_physical(e, &p, &ctx, why, sizeof why);
    if (!ok) fprintf(stderr, "    %s: %s\n", tb_effect_name(e), why);
    CHECK(ok || why[0]); // a refusal always says why
    return ok;
}

static int test_physical_ranges_of_listed_effects(void)
{
    // A tail that flexes: gain below 1, a lag of a fraction of a beat.
    CHECK(phys_is(TB_EFFECT_TAIL_FLEX, 0.85, 0.4, 0.05, 30));
    // What no flexible tail does: more than double the amplitude, a lag of
    // almost two whole beats backwards.
    CHECK(!phys_is(TB_EFFECT_TAIL_FLEX, 2.39, -10.9, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_TAIL_FLEX, 0.85, -1.0, 0.05, 30));
    // A servo lag of 0.1 s is a servo's; one on the fit's lower bound is not a finding.
    CHECK(phys_is(TB_EFFECT_SERVO_LAG, 0.1, 0, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_SERVO_LAG, 0.005, 0, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_SERVO_LAG, 2.0, 0, 0.05, 30));
    // A current slower than the robot, and one that is not.
    CHECK(phys_is(TB_EFFECT_CURRENT, 0.004, -0.003, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_CURRENT, 0.04, 0.03, 0.05, 30));
    // Bias-adapted drag that stays positive over the biases flown, and one that turns negative at 40 deg.
    CHECK(phys_is(TB_EFFECT_AOA_DRAG, 0.5, 4e-4, 0.05, 40));
    CHECK(!phys_is(TB_EFFECT_AOA_DRAG, -1.0, 0, 0.05, 40));
    // A damping is positive; zero (the fit's bound) is no damping found.
    CHECK(phys_is(TB_EFFECT_LINEAR_DRAG, 0.01, 0, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_LINEAR_DRAG, 0, 0, 0.05, 30));
    // A clock off by a few per cent, and one off by a third.
    CHECK(phys_is(TB_EFFECT_TIMEBASE, 1.04, 0, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_TIMEBASE, 1.35, 0, 0.05, 30));
    CHECK(phys_is(TB_EFFECT_BIAS_OFFSET, 0.06, 0, 0.05, 30));
    CHECK(!phys_is(TB_EFFECT_BIAS_OFFSET, 0.6, 0, 0.05, 30));
    return 0;
}
