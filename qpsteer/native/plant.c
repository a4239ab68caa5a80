/* plant.c: qpsteer.attitude.plant.Plant.rk4 of the rigid plant (massless CMGs), in C.
 *
 * The same arithmetic as Plant.rhs and Plant.rk4 in Python, operation for operation and in the same
 * order (IEEE double, no fused multiply-add: qpsteer builds it with -ffp-contract=off), and the same
 * libm cos, sin and sqrt that Python's math module calls: each step gives Python's bits. The servo is
 * ideal (no acceleration: the rates are states the simulator sets) or first order (bandwidth
 * (u - rate), clipped to the acceleration limit when there is one); no external moment.
 * qpsteer/native/__init__.py loads it (plant_kernel) and tests/native/test_plant_kernel.py holds it
 * to the Python plant bit for bit.
 */
#include <math.h>

#define QPSTEER_PLANT_VERSION 2
#define QPSTEER_PLANT_MAXN 36

/* Python's math.cos and math.sin call libm's cos and sin. Called through these pointers, so that the
 * compiler cannot merge the two calls into one sincos (another function of libm). */
static double (*volatile const libm_cos)(double) = cos;
static double (*volatile const libm_sin)(double) = sin;

int qpsteer_plant_version(void) { return QPSTEER_PLANT_VERSION; }
int qpsteer_plant_maxn(void) { return QPSTEER_PLANT_MAXN; }

typedef struct {
    int n;
    const double *rotor;  /* (n, 3): h0_i r_i, N m s */
    const double *torque; /* (n, 3): h0_i t_i, N m s */
    const double *offset; /* (3): the locked gimbals' momentum, N m s */
    const double *J;      /* (3, 3) row-major, kg m^2 */
    const double *Jinv;   /* (3, 3) row-major */
    int first_order;      /* 0: ideal servo (no acceleration), 1: bandwidth (u - rate) */
    double bandwidth;     /* 1/s */
    int limited;          /* 1: the acceleration is clipped to accel_limit */
    double accel_limit;   /* rad/s^2 */
    const double *u;      /* (n): the held, clipped command, rad/s */
} plant;

/* dx/dt of Plant.rhs (rigid), x and out of 7 + 2n doubles. */
static void rhs(const plant *p, const double *x, double *out) {
    int n = p->n, i;
    double q0 = x[0], q1 = x[1], q2 = x[2], q3 = x[3], w1 = x[4], w2 = x[5], w3 = x[6];
    const double *theta = x + 7, *theta_dot = x + 7 + n;
    double h1 = p->offset[0], h2 = p->offset[1], h3 = p->offset[2];
    double d1 = 0.0, d2 = 0.0, d3 = 0.0;
    const double *J = p->J, *I = p->Jinv;
    double H1, H2, H3, e1, e2, e3;
    for (i = 0; i < n; ++i) {
        const double *r = p->rotor + 3 * i, *t = p->torque + 3 * i;
        double th = theta[i], td = theta_dot[i];
        double c = libm_cos(th);
        double s = libm_sin(th);
        double a, b;
        h1 += r[0] * c + t[0] * s;
        h2 += r[1] * c + t[1] * s;
        h3 += r[2] * c + t[2] * s;
        a = c * td;
        b = s * td;
        d1 += t[0] * a - r[0] * b;
        d2 += t[1] * a - r[1] * b;
        d3 += t[2] * a - r[2] * b;
    }
    H1 = J[0] * w1 + J[1] * w2 + J[2] * w3 + h1;
    H2 = J[3] * w1 + J[4] * w2 + J[5] * w3 + h2;
    H3 = J[6] * w1 + J[7] * w2 + J[8] * w3 + h3;
    e1 = 0.0 - d1 - (w2 * H3 - w3 * H2);
    e2 = 0.0 - d2 - (w3 * H1 - w1 * H3);
    e3 = 0.0 - d3 - (w1 * H2 - w2 * H1);
    out[0] = 0.5 * (-q1 * w1 - q2 * w2 - q3 * w3);
    out[1] = 0.5 * (q0 * w1 + q2 * w3 - q3 * w2);
    out[2] = 0.5 * (q0 * w2 - q1 * w3 + q3 * w1);
    out[3] = 0.5 * (q0 * w3 + q1 * w2 - q2 * w1);
    out[4] = I[0] * e1 + I[1] * e2 + I[2] * e3;
    out[5] = I[3] * e1 + I[4] * e2 + I[5] * e3;
    out[6] = I[6] * e1 + I[7] * e2 + I[8] * e3;
    for (i = 0; i < n; ++i) {
        double acc = 0.0;
        out[7 + i] = theta_dot[i];
        if (p->first_order) {
            acc = p->bandwidth * (p->u[i] - theta_dot[i]);
            if (p->limited) {
                double lim = p->accel_limit;
                acc = acc > lim ? lim : (acc < -lim ? -lim : acc);
            }
        }
        out[7 + n + i] = acc;
    }
}

/* Plant.rk4: `steps` classical RK4 steps of dt from y (7 + 2n, in place), q renormalised after each.
 * Returns 0, or 1 + the step index at which the quaternion's norm was not finite or <= 1e-12 (y is
 * then that step's state before the renormalisation, as Python leaves it). */
int qpsteer_plant_rk4(int n, const double *rotor, const double *torque, const double *offset, const double *J,
                      const double *Jinv, int first_order, double bandwidth, int limited, double accel_limit,
                      const double *u, double dt, int steps, double *y) {
    plant p;
    double k1[7 + 2 * QPSTEER_PLANT_MAXN], k2[7 + 2 * QPSTEER_PLANT_MAXN], k3[7 + 2 * QPSTEER_PLANT_MAXN];
    double k4[7 + 2 * QPSTEER_PLANT_MAXN], z[7 + 2 * QPSTEER_PLANT_MAXN];
    double half = 0.5 * dt, sixth = dt / 6.0;
    int m = 7 + 2 * n, i, j;
    if (n < 1 || n > QPSTEER_PLANT_MAXN) return -1;
    p.n = n;
    p.rotor = rotor;
    p.torque = torque;
    p.offset = offset;
    p.J = J;
    p.Jinv = Jinv;
    p.first_order = first_order;
    p.bandwidth = bandwidth;
    p.limited = limited;
    p.accel_limit = accel_limit;
    p.u = u;
    for (i = 0; i < steps; ++i) {
        double norm;
        rhs(&p, y, k1);
        for (j = 0; j < m; ++j) z[j] = y[j] + half * k1[j];
        rhs(&p, z, k2);
        for (j = 0; j < m; ++j) z[j] = y[j] + half * k2[j];
        rhs(&p, z, k3);
        for (j = 0; j < m; ++j) z[j] = y[j] + dt * k3[j];
        rhs(&p, z, k4);
        for (j = 0; j < m; ++j) y[j] = y[j] + sixth * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
        norm = sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3]);
        if (!(isfinite(norm) && norm > 1e-12)) return 1 + i;
        for (j = 0; j < 4; ++j) y[j] = y[j] / norm;
    }
    return 0;
}

/* qpsteer_plant_rk4 on `count` states at once (qpsteer.attitude.batch): y (count, 7 + 2n) and u
 * (count, n), row-major; each row of y in place, failed[r] its qpsteer_plant_rk4's return value. */
void qpsteer_plant_rk4_rows(int count, int n, const double *rotor, const double *torque, const double *offset,
                            const double *J, const double *Jinv, int first_order, double bandwidth, int limited,
                            double accel_limit, const double *u, double dt, int steps, double *y, int *failed) {
    int r;
    for (r = 0; r < count; ++r)
        failed[r] = qpsteer_plant_rk4(n, rotor, torque, offset, J, Jinv, first_order, bandwidth, limited,
                                      accel_limit, u + (long)r * n, dt, steps, y + (long)r * (7 + 2 * n));
}
