/* @PREFIX@qp_kinematics.c: one gimbal state's kinematics and the closed-form pieces of the QP law
 * (qpsteer.model.kinematics.ArrayState, qpsteer.laws.schedules, qpsteer.laws.null.NondirectionalNull),
 * from the shared formulas of @PREFIX@steer_core.h (qpsteer/native/steer_core.h). */
#include "@PREFIX@qp.h"

@GEOMETRY@

/* J, J J^T, the cofactor vector and m (kinematics.ArrayState; the formulas of steer_core.h). */
void qp_kinematics(qp_ws *w, const double theta[QP_N]) {
    int j, r;
    double c, s;
    for (j = 0; j < QP_N; ++j) {
        c = cos(theta[j]);
        s = sin(theta[j]);
        for (r = 0; r < 3; ++r) w->rows[r][j] = QP_T[r][j] * c - QP_R[r][j] * s;
    }
    qps_gram(w->rows[0], w->rows[1], w->rows[2], QP_N, w->A);
#if QP_N == 4
    w->m = qps_cofactor4(w->rows[0], w->rows[1], w->rows[2], w->cof);
#else
    w->m = qps_measure_gram(w->A);
#endif
}

#if QP_HAS_NULL || QP_N != 4
/* An orthonormal basis of the row space of J by one-sided (Hestenes) Jacobi rotations: U[0..rank-1]
 * (rows with norm above 1e-15 of the largest, numpy.linalg.pinv's cut-off). */
static int qp_row_basis(const qp_ws *w, double U[3][QP_N]) {
    int sweep, p, qq, i, rank = 0;
    double norm[3], big = 0.0;
    memcpy(U, w->rows, sizeof w->rows);
    for (sweep = 0; sweep < 60; ++sweep) {
        int rotated = 0;
        for (p = 0; p < 2; ++p) {
            for (qq = p + 1; qq < 3; ++qq) {
                double al = 0.0, be = 0.0, ga = 0.0, zeta, t, c, s;
                for (i = 0; i < QP_N; ++i) {
                    al += U[p][i] * U[p][i];
                    be += U[qq][i] * U[qq][i];
                    ga += U[p][i] * U[qq][i];
                }
                if (ga == 0.0 || al == 0.0 || be == 0.0 || fabs(ga) <= 1e-15 * sqrt(al * be)) continue;
                rotated = 1;
                zeta = (be - al) / (2.0 * ga);
                t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                s = c * t;
                for (i = 0; i < QP_N; ++i) {
                    double up = U[p][i], uq = U[qq][i];
                    U[p][i] = c * up - s * uq;
                    U[qq][i] = s * up + c * uq;
                }
            }
        }
        if (!rotated) break;
    }
    for (p = 0; p < 3; ++p) {
        double acc = 0.0;
        for (i = 0; i < QP_N; ++i) acc += U[p][i] * U[p][i];
        norm[p] = sqrt(acc);
        if (norm[p] > big) big = norm[p];
    }
    for (p = 0; p < 3; ++p) {
        if (norm[p] > 1e-15 * big && norm[p] > 0.0) {
            for (i = 0; i < QP_N; ++i) U[rank][i] = U[p][i] / norm[p];
            ++rank;
        }
    }
    return rank;
}
#endif

/* The projection of x onto the null space of J (ArrayState.null_part). */
void qp_null_part(const qp_ws *w, const double x[QP_N], double out[QP_N]) {
    int i;
#if QP_N == 4
    double m2 = w->m * w->m, s = 0.0;
    if (m2 <= 1e-24 * QP_SCALE3 * QP_SCALE3) {
        for (i = 0; i < QP_N; ++i) out[i] = 0.0;
        return;
    }
    for (i = 0; i < QP_N; ++i) s += w->cof[i] * x[i];
    s /= m2;
    for (i = 0; i < QP_N; ++i) out[i] = s * w->cof[i];
#else
    double U[3][QP_N];
    int rank = qp_row_basis(w, U), p;
    for (i = 0; i < QP_N; ++i) out[i] = x[i];
    for (p = 0; p < rank; ++p) {
        double s = 0.0;
        for (i = 0; i < QP_N; ++i) s += U[p][i] * x[i];
        for (i = 0; i < QP_N; ++i) out[i] -= s * U[p][i];
    }
#endif
}

/* The SR schedule (laws.schedules.sr_gain) on the normalised measure. */
double qp_sr_gain(double m) { return qps_sr_gain(m, QP_K0, QP_K_MAX, QP_M_CR); }

/* The null preference x_ref and lambda (laws.null.NondirectionalNull.compute). */
double qp_null_preference(const qp_ws *w, double xr[QP_N]) {
    int i;
#if QP_HAS_NULL
    double mn = w->m / QP_SCALE3, lam = qps_null_gain(mn, QP_LAM_MAX, QP_M_LOW);
    if (mn <= QP_M_FLOOR) { /* the unit null vector from an orthonormal basis of the row space */
        double U[3][QP_N], v[4], dot = 0.0, f;
        int rank = qp_row_basis(w, U);
        if (rank < 3) {
            for (i = 0; i < 4; ++i) v[i] = 0.0;
        } else {
            (void)qps_cofactor4(U[0], U[1], U[2], v);
        }
        for (i = 0; i < 4; ++i) dot += v[i] * w->cof[i];
        f = QP_NORMALIZE ? lam : lam * mn;
        if (dot < 0.0) f = -f;
        for (i = 0; i < 4; ++i) xr[i] = f * v[i];
    } else {
        double scale = QP_NORMALIZE ? lam / w->m : lam / QP_SCALE3;
        for (i = 0; i < 4; ++i) xr[i] = scale * w->cof[i];
    }
    return lam;
#else
    (void)w;
    for (i = 0; i < QP_N; ++i) xr[i] = 0.0;
    return 0.0;
#endif
}

/* J^T (J J^T + k I)^-1 b by Cramer's rule (ArrayState.solve_damped; k > 0 here). */
void qp_solve_damped(const qp_ws *w, const double b[3], double k, double out[QP_N]) {
    double y[3];
    int j;
    qps_solve3(w->A, k, b, y);
    for (j = 0; j < QP_N; ++j) out[j] = w->rows[0][j] * y[0] + w->rows[1][j] * y[1] + w->rows[2][j] * y[2];
}

/* hdot / t and t, t a power of two near max |hdot_i| (qp.scaling.split_request). */
double qp_split_request(const double hdot[3], double b[3]) {
    double peak = fabs(hdot[0]), t;
    int e, i;
    if (fabs(hdot[1]) > peak) peak = fabs(hdot[1]);
    if (fabs(hdot[2]) > peak) peak = fabs(hdot[2]);
    if (peak < QP_HDOT_ZERO) {
        b[0] = b[1] = b[2] = 0.0;
        return 0.0;
    }
    if (QP_MODERATE_LOW <= peak && peak <= QP_MODERATE_HIGH) {
        for (i = 0; i < 3; ++i) b[i] = hdot[i];
        return 1.0;
    }
    frexp(peak, &e);
    t = ldexp(1.0, e - 1);
    for (i = 0; i < 3; ++i) b[i] = hdot[i] / t;
    return t;
}
