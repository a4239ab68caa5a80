/* @PREFIX@qp_frame.c: the generated QP law's step split around an outside solver, for the Python law
 * qpsteer.codegen.frame.NativeQPSteering (not part of a generated flight folder).
 *
 * The Python law hands the normalised QP to a backend (OSQP, DAQP, ...) between two calls:
 *   @PREFIX@frame_setup   steps 1-3 of @PREFIX@rates (qp_begin: kinematics, schedule, null preference,
 *                         the closed form) and, when the closed form leaves the box, the normalised QP
 *                         (qp_scaled_qp) and the bounds the closed form violates (qp_hint);
 *   @PREFIX@frame_finish  the backend's answer y checked by the KKT conditions (qp_kkt_ok) or refined by
 *                         the exact active set (qp_refine, from y with that hint), then the rates
 *                         x = D y, their null part and the torque error.
 * These are the functions @PREFIX@rates runs, so each number is the Python law's (the tests hold the
 * two equal bit for bit). The frame's state (one qp_frame, @PREFIX@frame_size() bytes) belongs to the
 * caller: one per law instance, so two laws never share it.
 *
 * The output vector (FRAME_OUT doubles):
 *   [0] kind: setup 0 (the closed form is inside the box), 1 (a QP), 2 (nearly a linear program);
 *       finish 1 (an optimum) or 0 (not optimal: the fallback is due)
 *   [1] m (setup) or the refinement's iterations (finish)
 *   [2] k_n (setup) or whether the refinement converged (finish)
 *   [3] lambda (setup) or whether the refinement ran (finish)
 *   [4] bound_active (setup: of the closed form; finish: of the answer)
 *   [5 ..] x (the rates), then the particular part, the null part (setup: x_ref), the torque error (3),
 *   then (setup, a QP) the normalised P (N x N, rows) and q (N).
 * A finish that returns 0 writes only [0..3]: the rates and x_ref of the setup stay for the fallback.
 */
#include "@PREFIX@qp.h"

typedef struct {
    qp_ws w;
    qp_step s;
    double hdot[3];
} qp_frame;

#define FRAME_X 5
#define FRAME_PART (FRAME_X + QP_N)
#define FRAME_NULL (FRAME_PART + QP_N)
#define FRAME_ERR (FRAME_NULL + QP_N)
#define FRAME_P (FRAME_ERR + 3)
#define FRAME_Q (FRAME_P + QP_N * QP_N)
#define FRAME_OUT (FRAME_Q + QP_N)

size_t @PREFIX@frame_size(void) { return sizeof(qp_frame); }

int @PREFIX@frame_out(void) { return FRAME_OUT; }

static void put_rates(const qp_frame *f, const double *x, const double *part, const double *nul,
                      double *out) {
    int i;
    for (i = 0; i < QP_N; ++i) {
        out[FRAME_X + i] = x[i];
        out[FRAME_PART + i] = part[i];
        out[FRAME_NULL + i] = nul[i];
    }
    qp_torque_error(&f->w, f->hdot, x, out + FRAME_ERR);
}

int @PREFIX@frame_setup(void *frame, const double theta[QP_N], const double hdot[3], double *out) {
    qp_frame *f = (qp_frame *)frame;
    qp_ws *w = &f->w;
    qp_step *s = &f->s;
    double inside;
    int i, j, linear;
    for (i = 0; i < 3; ++i) f->hdot[i] = hdot[i];
    inside = qp_begin(w, s, theta, hdot);
    out[1] = w->m;
    out[2] = s->k_n;
    out[3] = s->lam;
    out[4] = inside <= QP_ACTIVE_TOL;
    put_rates(f, s->x, s->part, s->xr, out);
    if (inside >= 0.0) return (int)(out[0] = 0.0);
    linear = qp_scaled_qp(w, s->b, s->t, s->c, s->xr);
    qp_hint(w, s->x);
    for (i = 0; i < QP_N; ++i) {
        for (j = 0; j < QP_N; ++j) out[FRAME_P + QP_N * i + j] = w->P[i][j];
        out[FRAME_Q + i] = w->q[i];
    }
    return (int)(out[0] = linear ? 2.0 : 1.0);
}

int @PREFIX@frame_finish(void *frame, const double y[QP_N], int refine, double *out) {
    qp_frame *f = (qp_frame *)frame;
    qp_ws *w = &f->w;
    double x[QP_N], nul[QP_N], part[QP_N];
    const double *answer = y;
    int i, iterations = 0, converged = 1, ran = 0;
    if (refine || !qp_kkt_ok(w, y)) {
        ran = 1;
        converged = qp_refine(w, y, w->hint, &iterations);
        out[1] = iterations;
        out[2] = converged;
        out[3] = ran;
        if (!converged && !qp_kkt_ok(w, w->y)) return (int)(out[0] = 0.0);
        answer = w->y;
    }
    out[1] = iterations;
    out[2] = converged;
    out[3] = ran;
    qp_unscale(answer, x);
    out[4] = QP_D - qp_fabs_max(x, QP_N) <= QP_ACTIVE_TOL;
    qp_null_part(w, x, nul);
    for (i = 0; i < QP_N; ++i) part[i] = x[i] - nul[i];
    put_rates(f, x, part, nul, out);
    return (int)(out[0] = 1.0);
}
