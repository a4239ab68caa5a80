/* steer_core.h: the kinematics and gain schedules of one gimbal state, in C, written once.
 *
 * The one C form of the formulas both C targets use: the native batch kernel (damped.c, compiled
 * by qpsteer.native) and the generated flight C of the QP law (qpsteer.codegen.qp_sources copies
 * this file next to the sources it writes, as <prefix>steer_core.h). Each function does the
 * operations of its Python source in the same order, so that with -ffp-contract=off (no fused
 * multiply-add) it gives the same bits:
 *
 *   qps_gram          J J^T from the rows of J        qpsteer.model.kinematics_batch (_sum_products)
 *   qps_cofactor4     the cofactor null vector, n = 4 qpsteer.model.kinematics.cofactor4
 *   qps_det3          det of a symmetric 3 x 3        qpsteer.model.kinematics.det3
 *   qps_solve3        Cramer's rule                   qpsteer.model.kinematics.cramer3
 *   qps_sr_gain       the SR schedule k(m)            qpsteer.laws.schedules.sr_gain_batch
 *   qps_null_gain     eq. (5)'s lambda(m)             qpsteer.laws.schedules.null_gain_batch
 *
 * It calls sqrt and fmin only (both exact or correctly rounded on every CPU); the powers are
 * products. Everything is static inline: including it in several files defines no symbol.
 * A symmetric 3 x 3 matrix is passed as its upper triangle (a00, a01, a02, a11, a12, a22).
 */
#ifndef QPSTEER_STEER_CORE_H
#define QPSTEER_STEER_CORE_H

#include <math.h>

/* J J^T (upper triangle) from the rows r0, r1, r2 of J (n entries each), sums from the left. */
static inline void qps_gram(const double *r0, const double *r1, const double *r2, int n, double A[6]) {
    double a00 = r0[0] * r0[0], a01 = r0[0] * r1[0], a02 = r0[0] * r2[0];
    double a11 = r1[0] * r1[0], a12 = r1[0] * r2[0], a22 = r2[0] * r2[0];
    int i;
    for (i = 1; i < n; ++i) {
        a00 = a00 + r0[i] * r0[i];
        a01 = a01 + r0[i] * r1[i];
        a02 = a02 + r0[i] * r2[i];
        a11 = a11 + r1[i] * r1[i];
        a12 = a12 + r1[i] * r2[i];
        a22 = a22 + r2[i] * r2[i];
    }
    A[0] = a00;
    A[1] = a01;
    A[2] = a02;
    A[3] = a11;
    A[4] = a12;
    A[5] = a22;
}

/* The cofactor null vector of the 3 x 4 J with rows a, b, d; returns m = |cof| (Binet-Cauchy). */
static inline double qps_cofactor4(const double *a, const double *b, const double *d, double cof[4]) {
    double p01 = b[0] * d[1] - b[1] * d[0];
    double p02 = b[0] * d[2] - b[2] * d[0];
    double p03 = b[0] * d[3] - b[3] * d[0];
    double p12 = b[1] * d[2] - b[2] * d[1];
    double p13 = b[1] * d[3] - b[3] * d[1];
    double p23 = b[2] * d[3] - b[3] * d[2];
    double msq;
    cof[0] = a[1] * p23 - a[2] * p13 + a[3] * p12;
    cof[1] = a[2] * p03 - a[0] * p23 - a[3] * p02;
    cof[2] = a[0] * p13 - a[1] * p03 + a[3] * p01;
    cof[3] = a[1] * p02 - a[0] * p12 - a[2] * p01;
    msq = cof[0] * cof[0];
    msq = msq + cof[1] * cof[1];
    msq = msq + cof[2] * cof[2];
    msq = msq + cof[3] * cof[3];
    return sqrt(msq);
}

/* The determinant of the symmetric A. */
static inline double qps_det3(const double A[6]) {
    return A[0] * (A[3] * A[5] - A[4] * A[4]) - A[1] * (A[1] * A[5] - A[4] * A[2]) +
           A[2] * (A[1] * A[4] - A[3] * A[2]);
}

/* m = sqrt(det(J J^T)) from J J^T (n != 4; a round-off negative determinant counts as 0). */
static inline double qps_measure_gram(const double A[6]) {
    double det = qps_det3(A);
    return sqrt(det > 0.0 ? det : 0.0);
}

/* y = (A + k I)^-1 b for the symmetric A by Cramer's rule (the adjugate over the determinant). */
static inline void qps_solve3(const double A[6], double k, const double b[3], double y[3]) {
    double a00 = A[0] + k, a01 = A[1], a02 = A[2], a11 = A[3] + k, a12 = A[4], a22 = A[5] + k;
    double c00 = a11 * a22 - a12 * a12;
    double c01 = a02 * a12 - a01 * a22;
    double c02 = a01 * a12 - a02 * a11;
    double c11 = a00 * a22 - a02 * a02;
    double c12 = a01 * a02 - a00 * a12;
    double c22 = a00 * a11 - a01 * a01;
    double det = a00 * c00 + a01 * c01 + a02 * c02;
    double inv = 1.0 / det;
    y[0] = (c00 * b[0] + c01 * b[1] + c02 * b[2]) * inv;
    y[1] = (c01 * b[0] + c11 * b[1] + c12 * b[2]) * inv;
    y[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) * inv;
}

/* The SR schedule on the normalised measure: min(k0 / m, k_max) for m <= m_cr, else 0; k_max at 0. */
static inline double qps_sr_gain(double m, double k0, double k_max, double m_cr) {
    double k = (m > 0.0) ? fmin(k0 / m, k_max) : k_max;
    return k * (double)(m <= m_cr);
}

/* m^6 as three products (never pow: a product is correctly rounded on every CPU). */
static inline double qps_sixth_power(double m) {
    double m2 = m * m;
    return m2 * m2 * m2;
}

/* lambda(m) of eq. (5): m^6 for m >= 1, m^-6 below, capped at lam_max (lam_max below m_low). */
static inline double qps_null_gain(double m, double lam_max, double m_low) {
    double m6 = qps_sixth_power(m);
    double p = (m >= 1.0) ? m6 : ((m <= m_low) ? lam_max : 1.0 / m6);
    return (lam_max < p) ? lam_max : p;
}

#endif /* QPSTEER_STEER_CORE_H */
