/* @PREFIX@qp.h: the shared part of the generated QP law (qpsteer.codegen.qp_sources, from the
 * template qpsteer/codegen/c/qp_law.h): its constants, its workspace and the functions its three
 * sources share. The law's interface is @PREFIX@steer.h; this header is internal to it.
 *
 * The sources follow qpsteer.laws.qp.QPSteering._step_exclusive for the box [-QP_D, QP_D]^N:
 *   @PREFIX@qp_kinematics.c  J, J J^T, m, the cofactor null vector, the SR schedule, the null
 *                            preference x_ref, the damped solve, the request's scale;
 *   @PREFIX@qp_solve.c       the normalised QP (qpsteer.qp.scaling) and its exact solution by the
 *                            primal active-set method of qpsteer.qp.active_set;
 *   @PREFIX@qp.c             the step: the closed form when it lies in the box, else the QP, else
 *                            the fallback (the closed form scaled into the box).
 * No heap allocation: the workspace (qp_ws, about 2 N^2 + 12 N doubles) is on the stack of the step.
 */
#ifndef @PREFIX_UPPER@QP_H
#define @PREFIX_UPPER@QP_H

#include <math.h>
#include <string.h>

#include "@PREFIX@steer.h"
#include "@PREFIX@steer_core.h"

#define QP_N @PREFIX_UPPER@N

#if QP_N != @N@
#error "qp law generated for another number of gimbals"
#endif

@CONSTANTS@

/* 0 (default): the active-set method starts from the closed-form rates (the law keeps no state and
 * is reentrant); 1: from the previous step's rates (static state, forgotten by reset), for comparison. */
#ifndef QP_WARM_START
#define QP_WARM_START 0
#endif

#if QP_HAS_NULL && QP_N != 4
#error "the nondirectional null preference needs N = 4"
#endif

typedef struct {
    double rows[3][QP_N];     /* J, N m s / rad */
    double A[6];              /* J J^T, upper triangle (a00, a01, a02, a11, a12, a22) */
    double cof[QP_N];         /* the cofactor null vector (N = 4) */
    double m;                 /* sqrt(det(J J^T)) */
    double P[QP_N][QP_N];     /* the normalised Hessian */
    double q[QP_N];           /* the normalised linear term */
    double hint[QP_N];        /* bounds the closed form violates: -1, +1, 0 */
    double y[QP_N];           /* the active-set iterate */
    double act[QP_N];         /* the working set: -1 lower, +1 upper, 0 free */
    double xs[QP_N];
    double Lf[QP_N][QP_N];    /* Cholesky factor of the free block */
    double rhs[QP_N];
} qp_ws;

/* One step's values before its QP (qp_begin; laws.qp.QPSteering._setup and _closed_form). */
typedef struct {
    double xr[QP_N];   /* the null preference, rad/s */
    double part[QP_N]; /* the closed-form SR rates (with k + eps), rad/s */
    double x[QP_N];    /* part + xr: the QP's optimum when it lies in the box */
    double b[3];       /* the request hdot / t */
    double t;          /* its scale (qp_split_request) */
    double k_n;        /* the SR weight, normalised (Step.k) */
    double k;          /* k_n h_ref^2 */
    double c;          /* k + K_FLOOR h_ref^2 */
    double lam;        /* the null gain */
} qp_step;

static inline double qp_fabs_max(const double *x, int n) {
    double v = fabs(x[0]);
    int i;
    for (i = 1; i < n; ++i) {
        if (fabs(x[i]) > v) v = fabs(x[i]);
    }
    return v;
}

static inline double qp_logp(double v) { return v > 0.0 ? log(v) : -HUGE_VAL; }

static inline double qp_clamp(double v, double lo, double hi) {
    double w = v < lo ? lo : v;
    return w > hi ? hi : w;
}

/* The functions the sources share, under the law's prefix (several generated laws can be linked together). */
#define qp_kinematics @PREFIX@qp_kinematics
#define qp_null_part @PREFIX@qp_null_part
#define qp_sr_gain @PREFIX@qp_sr_gain
#define qp_null_preference @PREFIX@qp_null_preference
#define qp_solve_damped @PREFIX@qp_solve_damped
#define qp_split_request @PREFIX@qp_split_request
#define qp_kkt_ok @PREFIX@qp_kkt_ok
#define qp_refine @PREFIX@qp_refine
#define qp_scaled_qp @PREFIX@qp_scaled_qp
#define qp_begin @PREFIX@qp_begin
#define qp_hint @PREFIX@qp_hint
#define qp_unscale @PREFIX@qp_unscale
#define qp_torque_error @PREFIX@qp_torque_error

void qp_kinematics(qp_ws *w, const double theta[QP_N]);
void qp_null_part(const qp_ws *w, const double x[QP_N], double out[QP_N]);
double qp_sr_gain(double m);
double qp_null_preference(const qp_ws *w, double xr[QP_N]);
void qp_solve_damped(const qp_ws *w, const double b[3], double k, double out[QP_N]);
double qp_split_request(const double hdot[3], double b[3]);
int qp_kkt_ok(const qp_ws *w, const double y[QP_N]);
int qp_refine(qp_ws *w, const double y0[QP_N], const double *hint, int *iterations);
int qp_scaled_qp(qp_ws *w, const double b[3], double t, double c, const double xr[QP_N]);
/* Steps 1-3 (qp.c): returns the margin QP_D - max |x| of the closed form (>= 0: inside the box). */
double qp_begin(qp_ws *w, qp_step *s, const double theta[QP_N], const double hdot[3]);
/* w->hint: the bounds the closed-form rates x violate (+1 upper, -1 lower, 0 none). */
void qp_hint(qp_ws *w, const double x[QP_N]);
/* The rates x = QP_D y of a normalised answer y (qp.scaling.unscale): y clipped onto [-1, 1]. */
void qp_unscale(const double y[QP_N], double x[QP_N]);
/* hdot - J x (laws.base.finish_step's order). */
void qp_torque_error(const qp_ws *w, const double hdot[3], const double x[QP_N], double out[3]);

#endif
