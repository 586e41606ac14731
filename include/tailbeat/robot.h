/// \file robot.h
/// Robot and hydrodynamic parameters: the paper's Table 1 robot with the
/// coefficients of Sections 3.2, 4.1 and 4.2, and their INI file format
/// (docs/formats.md, "Robot parameters").
#ifndef TAILBEAT_ROBOT_H
#define TAILBEAT_ROBOT_H

#include <stdio.h>

#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// One robot. All values SI.
typedef struct tb_robot {
    // [body]
    double mass_kg;            ///< m_b
    double c_m;                ///< body centre C to tail joint A
    double area_m2;            ///< reference surface S of (19)-(20)
    double inertia_kgm2;       ///< J_bz
    double added_mass_x_kg;    ///< -X_{dV_Cx}
    double added_mass_y_kg;    ///< -Y_{dV_Cy}
    double added_inertia_kgm2; ///< -N_{d omega_z}
    // [tail]
    double tail_length_m;      ///< L
    double tail_depth_m;       ///< d (virtual mass per length m = pi/4 rho d^2)
    // [water]
    double rho_kgm3;           ///< water density
    // [hydro] constant-drag model, Sec 3.2
    double cd;                 ///< C_D
    double cl_beta;            ///< C_L_beta, 1/rad (lift (20))
    double kd_kgm2;            ///< K_D
    // [adapt] eqs (29)-(30), Sec 4.1 (lift (20))
    double cd0, cd1;           ///< C'_D0, C'_D1 (1/rad^2)
    double kd0_kgm2, kd1_kgm2; ///< K'_D0, K'_D1 (kg m^2/rad)
    // [bias_lift] lift from the bias (31), Sec 4.2
    double cl_bias;            ///< C'_L_beta (1/rad), 0.935
    double cd_bias;            ///< C_D identified with (31), 0.2131
    double kd_bias_kgm2;       ///< K_D identified with (31), 1.144e-3
    /// Adaptation law (29)-(30) identified with lift (31). The paper does not
    /// print these; NaN until identified (tailbeat compare does it).
    double cd0_bias, cd1_bias, kd0_bias_kgm2, kd1_bias_kgm2;
} tb_robot;

/// The built-in default: Table 1 and the coefficients of Secs 3.2, 4.1, 4.2.
tb_robot tb_robot_default(void);

/// Reads an INI file over the defaults. Unknown sections or keys, values that
/// are not finite numbers and physically impossible values are errors naming
/// the file and line.
tb_status tb_robot_load(const char *path, tb_robot *out);

/// Checks every parameter (positive masses, lengths, density; finite, non-
/// negative coefficients). `where` prefixes the message (a file name or "robot").
tb_status tb_robot_validate(const tb_robot *r, const char *where);

/// Writes the robot as an INI file that tb_robot_load() reads back exactly.
void tb_robot_write(FILE *f, const tb_robot *r);

#ifdef __cplusplus
}
#endif
#endif
