/* @PREFIX@qp_solve.c: the QP law's box QP in normalised form and its exact solution
 * (qpsteer.qp.problem.sr_scaled, qpsteer.qp.scaling.scale_qp, qpsteer.qp.active_set, qpsteer.qp.verify). */
#include "@PREFIX@qp.h"

/* Solve A x = b for the k x k free block in w->Lf (Cholesky); 0 if not positive definite. */
static int cholesky_solve(qp_ws *w, int k, const int *idx, double *x) {
    int i, j, p;
    double y[QP_N];
    for (i = 0; i < k; ++i) {
        for (j = 0; j < i; ++j) {
            double s = 0.0;
            for (p = 0; p < j; ++p) s += w->Lf[i][p] * w->Lf[j][p];
            w->Lf[i][j] = (w->P[idx[i]][idx[j]] - s) / w->Lf[j][j];
        }
        {
            double s = 0.0, v;
            for (p = 0; p < i; ++p) s += w->Lf[i][p] * w->Lf[i][p];
            v = w->P[idx[i]][idx[i]] - s;
            if (!(v > 0.0)) return 0;
            w->Lf[i][i] = sqrt(v);
        }
    }
    for (i = 0; i < k; ++i) {
        double s = 0.0;
        for (p = 0; p < i; ++p) s += w->Lf[i][p] * y[p];
        y[i] = (w->rhs[i] - s) / w->Lf[i][i];
    }
    for (i = k - 1; i >= 0; --i) {
        double s = 0.0;
        for (p = i + 1; p < k; ++p) s += w->Lf[p][i] * x[p];
        x[i] = (y[i] - s) / w->Lf[i][i];
    }
    return 1;
}

/* The KKT conditions of the normalised QP on [-1, 1]^N at y (qp.verify.kkt_ok). */
int qp_kkt_ok(const qp_ws *w, const double y[QP_N]) {
    const double edge = 1.0 - QP_KKT_EDGE;
    int i, j;
    for (i = 0; i < QP_N; ++i) {
        double g = w->P[i][0] * y[0];
        for (j = 1; j < QP_N; ++j) g += w->P[i][j] * y[j];
        g += w->q[i];
        if (y[i] >= edge) {
            if (g > QP_KKT_TOL) return 0;
        } else if (y[i] <= -edge) {
            if (g < -QP_KKT_TOL) return 0;
        } else if (!(fabs(g) <= QP_KKT_TOL)) {
            return 0;
        }
    }
    return 1;
}

/* The primal active-set method on [-1, 1]^N from y0 with the working set hint (active_set._refine with
 * lb = -1, ub = 1, scale = 1). Leaves the answer in w->y; returns 1 if the KKT conditions hold. */
int qp_refine(qp_ws *w, const double y0[QP_N], const double *hint, int *iterations) {
    const double near = QP_NEAR_BOUND * 2.0;
    double trace = 0.0, qq = 0.0, gtol, sol[QP_N];
    int i, j, it, nf, free_idx[QP_N];
    for (i = 0; i < QP_N; ++i) {
        w->y[i] = qp_clamp(y0[i], -1.0, 1.0);
        w->act[i] = 0.0;
        trace += w->P[i][i];
        qq += w->q[i] * w->q[i];
        if (w->y[i] <= -1.0 + near) {
            w->act[i] = -1.0;
        } else if (w->y[i] >= 1.0 - near) {
            w->act[i] = 1.0;
        }
        if (hint != 0 && hint[i] != 0.0) {
            w->act[i] = hint[i];
            w->y[i] = hint[i] < 0.0 ? -1.0 : 1.0;
        }
    }
    gtol = QP_MULTIPLIER_RTOL * (trace * (1.0 + 2.0 * 1.0) + sqrt(qq));
    for (it = 1; it <= QP_REFINE_CAP; ++it) {
        double *xb = w->xs;
        nf = 0;
        for (i = 0; i < QP_N; ++i) {
            xb[i] = w->act[i] == 0.0 ? 0.0 : w->act[i];
            if (w->act[i] == 0.0) free_idx[nf++] = i;
        }
        if (nf > 0) {
            double alpha = 1.0, side = 0.0;
            int jb = -1;
            for (j = 0; j < nf; ++j) {
                int r = free_idx[j];
                double s = 0.0;
                for (i = 0; i < QP_N; ++i) s += w->P[r][i] * xb[i];
                w->rhs[j] = -(w->q[r] + s);
            }
            if (!cholesky_solve(w, nf, free_idx, sol)) {
                *iterations = it;
                return 0;
            }
            for (j = 0; j < nf; ++j) xb[free_idx[j]] = sol[j];
            for (j = 0; j < nf; ++j) {
                int r = free_idx[j];
                double t, sd;
                if (xb[r] < -1.0) {
                    t = (-1.0 - w->y[r]) / (xb[r] - w->y[r]);
                    sd = -1.0;
                } else if (xb[r] > 1.0) {
                    t = (1.0 - w->y[r]) / (xb[r] - w->y[r]);
                    sd = 1.0;
                } else {
                    continue;
                }
                if (jb < 0 || t < alpha) {
                    alpha = t;
                    jb = r;
                    side = sd;
                }
            }
            if (jb >= 0) { /* step towards xs up to the first bound it meets, and add that bound */
                double step = alpha > 0.0 ? alpha : 0.0;
                for (i = 0; i < QP_N; ++i) w->y[i] = qp_clamp(w->y[i] + step * (xb[i] - w->y[i]), -1.0, 1.0);
                w->act[jb] = side;
                w->y[jb] = side < 0.0 ? -1.0 : 1.0;
                continue;
            }
            for (i = 0; i < QP_N; ++i) w->y[i] = xb[i];
            if (nf == QP_N) {
                *iterations = it;
                return 1;
            }
        } else {
            for (i = 0; i < QP_N; ++i) w->y[i] = xb[i];
        }
        { /* KKT: at the lower bound the gradient must be >= 0, at the upper bound <= 0 */
            int jw = -1;
            double worst = gtol;
            for (i = 0; i < QP_N; ++i) {
                if (w->act[i] != 0.0) {
                    double g = 0.0, v;
                    for (j = 0; j < QP_N; ++j) g += w->P[i][j] * w->y[j];
                    v = w->act[i] * (g + w->q[i]);
                    if (v > worst) {
                        jw = i;
                        worst = v;
                    }
                }
            }
            if (jw < 0) {
                *iterations = it;
                return 1;
            }
            w->act[jw] = 0.0;
        }
    }
    *iterations = QP_REFINE_CAP;
    return 0;
}

/* The normalised QP (qp.problem.sr_scaled / qp.scaling.scale_qp for [-D, D]^N); returns "nearly linear". */
int qp_scaled_qp(qp_ws *w, const double b[3], double t, double c, const double xr[QP_N]) {
    double q1[QP_N], q0[QP_N], diag[QP_N];
    int i, j, any_q0 = 0, linear;
    double log_d = log(QP_D), log_t = qp_logp(t), quad, ratio, log_sigma, p_max;
    for (j = 0; j < QP_N; ++j) {
        double jt = w->rows[0][j] * b[0] + w->rows[1][j] * b[1] + w->rows[2][j] * b[2];
        diag[j] = w->rows[0][j] * w->rows[0][j] + w->rows[1][j] * w->rows[1][j] +
                  w->rows[2][j] * w->rows[2][j] + c;
        if (t == 1.0) { /* the whole linear term in one piece */
            q1[j] = -jt - c * xr[j];
            q0[j] = 0.0;
        } else { /* t q1 + q0, so that t q1 is never formed */
            q1[j] = -jt - c * 0.0;
            q0[j] = -c * xr[j];
            if (q0[j] != 0.0) any_q0 = 1;
        }
    }
    for (i = 0; i < QP_N; ++i) {
        for (j = 0; j < QP_N; ++j) {
            w->P[i][j] = i == j ? diag[i]
                                : w->rows[0][i] * w->rows[0][j] + w->rows[1][i] * w->rows[1][j] +
                                      w->rows[2][i] * w->rows[2][j];
        }
    }
    if (!any_q0) { /* one factor on P (d / sigma) and one on q (t / sigma): uniform_factors */
        double g_max = qp_fabs_max(q1, QP_N);
        p_max = diag[0];
        for (i = 1; i < QP_N; ++i) {
            if (diag[i] > p_max) p_max = diag[i];
        }
        log_sigma = log_d + qp_logp(p_max);
        if (g_max > 0.0 && log_t + log(g_max) > log_sigma) log_sigma = log_t + log(g_max);
        quad = exp(log_d - log_sigma);
        linear = quad * p_max < QP_NEAR_LINEAR;
        if (quad * p_max < QP_QUAD_FLOOR) quad = QP_QUAD_FLOOR / p_max;
        ratio = exp(log_t - log_sigma < 700.0 ? log_t - log_sigma : 700.0);
        for (i = 0; i < QP_N; ++i) {
            for (j = 0; j < QP_N; ++j) w->P[i][j] *= quad;
            w->q[i] = q1[i] * ratio;
        }
        if (quad < QP_TINY_FACTOR || ratio < QP_TINY_FACTOR) {
            for (i = 0; i < QP_N; ++i) {
                for (j = 0; j < QP_N; ++j) {
                    if (fabs(w->P[i][j]) < QP_FLUSH) w->P[i][j] = 0.0;
                }
                if (fabs(w->q[i]) < QP_FLUSH) w->q[i] = 0.0;
            }
        }
    } else { /* scale_qp's general form, box centre 0, every gimbal of half-width D */
        double b_max = qp_fabs_max(q0, QP_N), g_max = qp_fabs_max(q1, QP_N), inv_sigma, cand;
        int flush = 0;
        p_max = 0.0;
        for (i = 0; i < QP_N; ++i) {
            double r = qp_fabs_max(w->P[i], QP_N);
            if (i == 0 || r > p_max) p_max = r;
        }
        log_sigma = log_d + qp_logp(p_max);
        cand = qp_logp(b_max);
        if (cand > log_sigma) log_sigma = cand;
        cand = log_t + qp_logp(g_max);
        if (cand > log_sigma) log_sigma = cand;
        quad = exp(log_d - log_sigma);
        linear = quad * p_max < QP_NEAR_LINEAR;
        if (quad * p_max < QP_QUAD_FLOOR) quad = QP_QUAD_FLOOR / p_max;
        inv_sigma = exp(-log_sigma);
        ratio = exp(log_t - log_sigma < 700.0 ? log_t - log_sigma : 700.0);
        for (i = 0; i < QP_N; ++i) {
            for (j = 0; j < QP_N; ++j) {
                w->P[i][j] *= quad;
                if (w->P[i][j] != 0.0 && fabs(w->P[i][j]) < QP_FLUSH) flush = 1;
            }
            w->q[i] = q0[i] * inv_sigma + q1[i] * ratio;
            if (w->q[i] != 0.0 && fabs(w->q[i]) < QP_FLUSH) flush = 1;
        }
        if (flush) {
            for (i = 0; i < QP_N; ++i) {
                for (j = 0; j < QP_N; ++j) {
                    if (fabs(w->P[i][j]) < QP_FLUSH) w->P[i][j] = 0.0;
                }
                if (fabs(w->q[i]) < QP_FLUSH) w->q[i] = 0.0;
            }
        }
    }
    return linear;
}
