/* hand_sr_null_pyramid.c: sr+null on the 54.73 deg pyramid (h0 = 1 N m s), written by hand.
 *
 * The baseline of bench_codegen.py's hand table (issue 29: the generated C sr+null within 1.3x of a
 * hand-written C of the same formulas). It is a measurement reference, not a second source of the
 * law: it implements qpsteer_steer.h's qpsteer_rates for the default sr+null (k0 = 0.1,
 * k_max = 0.2, m_cr = 1, lambda_max = 3, eq. (5) as printed) with the same input checks, and the
 * benchmark requires its checksum to equal the generated law's on the same states. Near singular
 * states (m <= 1e-6), where the law takes the SVD, it returns QPSTEER_BAD_INPUT: the benchmark's
 * states never go there.
 */
#include <math.h>

#include "qpsteer_steer.h"

#define C_B 0.5774302165486729 /* cos(54.73 deg) */
#define S_B 0.816440043736558  /* sin(54.73 deg) */
#define M_LOW 0.8326831776556043 /* lambda_max^(-1/6) */

static const double R[3][4] = {{0, -1, 0, 1}, {1, 0, -1, 0}, {0, 0, 0, 0}};
static const double T[3][4] = {{-C_B, 0, C_B, 0}, {0, -C_B, 0, C_B}, {S_B, S_B, S_B, S_B}};

static double det3(const double J[3][4], int a, int b, int c) {
    return J[0][a] * (J[1][b] * J[2][c] - J[2][b] * J[1][c]) - J[0][b] * (J[1][a] * J[2][c] - J[2][a] * J[1][c]) +
           J[0][c] * (J[1][a] * J[2][b] - J[2][a] * J[1][b]);
}

int qpsteer_rates(const double theta[4], const double hdot[3], double t, double td[4], qpsteer_info *info) {
    double J[3][4], cof[4], A[3][3], x[3], m, k, lam, m6, d;
    int i, r, c;
    for (i = 0; i < 4; ++i)
        if (!isfinite(theta[i])) return QPSTEER_BAD_INPUT;
    for (i = 0; i < 3; ++i)
        if (!isfinite(hdot[i]) || fabs(hdot[i]) > 1e12) return QPSTEER_BAD_INPUT;
    if (!isfinite(t)) return QPSTEER_BAD_INPUT;
    for (i = 0; i < 4; ++i) {
        double sn = sin(theta[i]), cs = cos(theta[i]);
        for (r = 0; r < 3; ++r) J[r][i] = -R[r][i] * sn + T[r][i] * cs;
    }
    cof[0] = det3(J, 1, 2, 3);
    cof[1] = -det3(J, 0, 2, 3);
    cof[2] = det3(J, 0, 1, 3);
    cof[3] = -det3(J, 0, 1, 2);
    m = sqrt(cof[0] * cof[0] + cof[1] * cof[1] + cof[2] * cof[2] + cof[3] * cof[3]);
    if (m <= 1e-6) return QPSTEER_BAD_INPUT;
    k = (m <= 1.0) ? fmin(0.1 / m, 0.2) : 0.0;
    for (r = 0; r < 3; ++r)
        for (c = 0; c < 3; ++c)
            A[r][c] = J[r][0] * J[c][0] + J[r][1] * J[c][1] + J[r][2] * J[c][2] + J[r][3] * J[c][3] + (r == c ? k : 0.0);
    d = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
        A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    x[0] = (hdot[0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (hdot[1] * A[2][2] - A[1][2] * hdot[2]) +
            A[0][2] * (hdot[1] * A[2][1] - A[1][1] * hdot[2])) / d;
    x[1] = (A[0][0] * (hdot[1] * A[2][2] - A[1][2] * hdot[2]) - hdot[0] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
            A[0][2] * (A[1][0] * hdot[2] - hdot[1] * A[2][0])) / d;
    x[2] = (A[0][0] * (A[1][1] * hdot[2] - hdot[1] * A[2][1]) - A[0][1] * (A[1][0] * hdot[2] - hdot[1] * A[2][0]) +
            hdot[0] * (A[1][0] * A[2][1] - A[1][1] * A[2][0])) / d;
    m6 = m * m * m;
    m6 *= m6;
    lam = m >= 1.0 ? m6 : (m <= M_LOW ? 3.0 : 1.0 / m6);
    lam = fmin(lam, 3.0);
    for (i = 0; i < 4; ++i) {
        info->particular[i] = J[0][i] * x[0] + J[1][i] * x[1] + J[2][i] * x[2];
        info->null[i] = lam * cof[i];
        td[i] = info->particular[i] + info->null[i];
    }
    for (r = 0; r < 3; ++r)
        info->torque_error[r] = hdot[r] - (J[r][0] * td[0] + J[r][1] * td[1] + J[r][2] * td[2] + J[r][3] * td[3]);
    info->m = m;
    info->k = k;
    info->lam = lam;
    info->singular = info->fallback = info->iterations = info->bound_active = 0;
    info->status = QPSTEER_OK;
    return QPSTEER_OK;
}

void qpsteer_reset(void) {}
