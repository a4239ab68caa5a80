/* qpsteer native kernel: the damped (SR / pseudoinverse) step of N gimbal states, with the
 * nondirectional null motion of eq. (5), for law.rates_batch.
 *
 * Every quantity is computed by the operations of qpsteer.model.kinematics_batch.BatchState and
 * qpsteer.laws.batch.damped_step_state, in the same order, in IEEE double arithmetic (built with
 * -ffp-contract=off: no fused multiply-add); the formulas are those of steer_core.h, the one C
 * form the generated flight C shares. The kernel calls no transcendental function: the
 * cosines and sines of the gimbal angles come from numpy (the values the numpy path uses), the
 * powers of eq. (5) are products, and the only functions of libm it calls are sqrt (correctly
 * rounded by IEEE 754 on every CPU) and fmin (exact). So each row equals the numpy row bit for bit
 * on any CPU, whatever SIMD code numpy's own functions run (tests/native/test_native.py checks that the
 * source and the built library call nothing else). The branches that numpy takes through an SVD
 * (the truncated pseudoinverse of mp near a singular state, the unit null vector at m <= M_FLOOR)
 * are not computed here: their rows are flagged in `redo` and the caller recomputes them with numpy.
 *
 * The function is reentrant (no globals, no allocation): callers run disjoint row ranges on
 * several threads.
 */
#include <math.h>
#include <stddef.h>

#include "steer_core.h"

#define QPS_NATIVE_MAXN 64

/* The ABI version: the Python loader checks it. */
int qpsteer_native_version(void) { return 2; }

int qpsteer_native_maxn(void) { return QPS_NATIVE_MAXN; }

/* Arguments:
 *   N, n           states and CMGs (n <= QPS_NATIVE_MAXN; n == 4 when null_mode != 0)
 *   R, T           the array's scaled columns, row-major (3, n): J[r][i] = T[r][i] cos - R[r][i] sin
 *   scale3         h_ref^3; h2 = h_ref * h_ref
 *   svd_thr        PINV_SVD_SWITCH * h_ref^3 (k == 0 and m below it: redo)
 *   cth, sth       (N, n): cos and sin of the gimbal angles (numpy's), row-major; hdot (N, 3) N m
 *   schedule       0: k = 0 (pseudoinverse); 1: SR, k = min(k0 / m, kmax) for m <= mcr, else 0
 *   null_mode      0: none; 1: lambda(m) n / h_ref^3; 2: lambda(m) n / m (normalized)
 *   lam_max, m_low, m_floor   the null gain's cap, m below which it is lam_max, and M_FLOOR
 * Outputs, row-major: theta_dot, particular, null (N, n); m, k, lam (N); err (N, 3); redo (N).
 */
void qpsteer_damped_batch(long N, int n, const double *R, const double *T, double scale3, double h2,
                          double svd_thr, const double *cth, const double *sth, const double *hdot,
                          int schedule, double k0,
                          double kmax, double mcr, int null_mode, double lam_max, double m_low,
                          double m_floor, double *theta_dot, double *particular, double *nullr,
                          double *m_out, double *k_out, double *lam_out, double *err, unsigned char *redo)
{
    double r0[QPS_NATIVE_MAXN], r1[QPS_NATIVE_MAXN], r2[QPS_NATIVE_MAXN];
    double cof[4];
    for (long j = 0; j < N; ++j) {
        const double *cj = cth + j * n, *sj = sth + j * n;
        const double *b = hdot + 3 * j;
        for (int i = 0; i < n; ++i) {
            double c = cj[i], s = sj[i];
            r0[i] = T[i] * c - R[i] * s;
            r1[i] = T[n + i] * c - R[n + i] * s;
            r2[i] = T[2 * n + i] * c - R[2 * n + i] * s;
        }
        double A[6], y[3];
        qps_gram(r0, r1, r2, n, A);
        double m = (n == 4) ? qps_cofactor4(r0, r1, r2, cof) : qps_measure_gram(A);
        double mn = m / scale3;
        double k = (schedule == 1) ? qps_sr_gain(mn, k0, kmax, mcr) : 0.0;
        unsigned char again = (k == 0.0) && (m < svd_thr);
        /* The damped solve J^T (J J^T + k h_ref^2 I)^-1 b by Cramer's rule. */
        qps_solve3(A, k * h2, b, y);
        double y0 = y[0], y1 = y[1], y2 = y[2];
        double lam = 0.0, scale = 0.0;
        if (null_mode != 0) {
            lam = qps_null_gain(mn, lam_max, m_low);
            scale = (null_mode == 2) ? lam / m : lam / scale3;
            again = again || (mn <= m_floor);
        }
        double *x = theta_dot + j * n, *pa = particular + j * n, *nu = nullr + j * n;
        double j0 = 0.0, j1 = 0.0, j2 = 0.0;
        for (int i = 0; i < n; ++i) {
            double pi = r0[i] * y0 + r1[i] * y1 + r2[i] * y2;
            double ni = (null_mode != 0) ? scale * cof[i] : 0.0;
            double xi = pi + ni;
            pa[i] = pi;
            nu[i] = ni;
            x[i] = xi;
            if (i == 0) {
                j0 = r0[0] * xi;
                j1 = r1[0] * xi;
                j2 = r2[0] * xi;
            } else {
                j0 = j0 + r0[i] * xi;
                j1 = j1 + r1[i] * xi;
                j2 = j2 + r2[i] * xi;
            }
        }
        err[3 * j] = b[0] - j0;
        err[3 * j + 1] = b[1] - j1;
        err[3 * j + 2] = b[2] - j2;
        m_out[j] = m;
        k_out[j] = k;
        lam_out[j] = lam;
        redo[j] = again;
    }
}
