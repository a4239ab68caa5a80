/* qpsteer native kernel: the damped (SR / pseudoinverse) step of N gimbal states, with the
 * nondirectional null motion of eq. (5), for law.rates_batch.
 *
 * Every quantity is computed by the operations of qpsteer.model.kinematics_batch.BatchState and
 * qpsteer.laws.batch.damped_step_state, in the same order, in IEEE double arithmetic (built with
 * -ffp-contract=off: no fused multiply-add). The kernel calls no transcendental function: the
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
        double a00 = r0[0] * r0[0], a01 = r0[0] * r1[0], a02 = r0[0] * r2[0];
        double a11 = r1[0] * r1[0], a12 = r1[0] * r2[0], a22 = r2[0] * r2[0];
        for (int i = 1; i < n; ++i) {
            a00 = a00 + r0[i] * r0[i];
            a01 = a01 + r0[i] * r1[i];
            a02 = a02 + r0[i] * r2[i];
            a11 = a11 + r1[i] * r1[i];
            a12 = a12 + r1[i] * r2[i];
            a22 = a22 + r2[i] * r2[i];
        }
        double m;
        if (n == 4) {
            double p01 = r1[0] * r2[1] - r1[1] * r2[0];
            double p02 = r1[0] * r2[2] - r1[2] * r2[0];
            double p03 = r1[0] * r2[3] - r1[3] * r2[0];
            double p12 = r1[1] * r2[2] - r1[2] * r2[1];
            double p13 = r1[1] * r2[3] - r1[3] * r2[1];
            double p23 = r1[2] * r2[3] - r1[3] * r2[2];
            cof[0] = r0[1] * p23 - r0[2] * p13 + r0[3] * p12;
            cof[1] = r0[2] * p03 - r0[0] * p23 - r0[3] * p02;
            cof[2] = r0[0] * p13 - r0[1] * p03 + r0[3] * p01;
            cof[3] = r0[1] * p02 - r0[0] * p12 - r0[2] * p01;
            double msq = cof[0] * cof[0];
            msq = msq + cof[1] * cof[1];
            msq = msq + cof[2] * cof[2];
            msq = msq + cof[3] * cof[3];
            m = sqrt(msq);
        } else {
            double det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02)
                         + a02 * (a01 * a12 - a11 * a02);
            m = sqrt(det >= 0.0 ? det : 0.0);
        }
        double mn = m / scale3;
        double k = 0.0;
        if (schedule == 1) {
            k = fmin(k0 / mn, kmax);
            k = k * (double)(mn <= mcr);
        }
        unsigned char again = (k == 0.0) && (m < svd_thr);
        /* The damped solve J^T (J J^T + k h_ref^2 I)^-1 b by Cramer's rule. */
        double ks = k * h2;
        double d00 = a00 + ks, d11 = a11 + ks, d22 = a22 + ks;
        double c00 = d11 * d22 - a12 * a12;
        double c01 = a02 * a12 - a01 * d22;
        double c02 = a01 * a12 - a02 * d11;
        double c11 = d00 * d22 - a02 * a02;
        double c12 = a01 * a02 - d00 * a12;
        double c22 = d00 * d11 - a01 * a01;
        double det = d00 * c00 + a01 * c01 + a02 * c02;
        double inv = 1.0 / det;
        double y0 = (c00 * b[0] + c01 * b[1] + c02 * b[2]) * inv;
        double y1 = (c01 * b[0] + c11 * b[1] + c12 * b[2]) * inv;
        double y2 = (c02 * b[0] + c12 * b[1] + c22 * b[2]) * inv;
        double lam = 0.0, scale = 0.0;
        if (null_mode != 0) {
            /* lambda(m) = m^6 above m = 1, m^-6 below (as qpsteer.laws.null.sixth_power). */
            double m2 = mn * mn;
            double m6 = m2 * m2 * m2;
            double p = (mn >= 1.0) ? m6 : ((mn <= m_low) ? lam_max : 1.0 / m6);
            lam = (lam_max < p) ? lam_max : p;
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
