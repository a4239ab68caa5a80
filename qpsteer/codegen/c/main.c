/* main.c: one step of the generated law "@LAW@" at the start state, printed (qpsteer @VERSION@).
 * Build: make && ./main */
#include <stdio.h>

#include "@PREFIX@steer.h"

int main(void) {
    double theta[@PU@N] = {@THETA0@};   /* rad */
    double hdot[3] = {@HDOT0@};         /* N m */
    double theta_dot[@PU@N];
    @PREFIX@info info;
    int i;
    int status = @PREFIX@rates(theta, hdot, 0.0, theta_dot, &info);
    printf("law @LAW@, %d CMGs: status %d, m %.17g, k %.17g, lam %.17g, singular %d\n", @PU@N, status,
        info.m, info.k, info.lam, info.singular);
    for (i = 0; i < @PU@N; ++i) printf("theta_dot[%d] %.17g\n", i, theta_dot[i]);
    for (i = 0; i < 3; ++i) printf("torque_error[%d] %.17g\n", i, info.torque_error[i]);
    return status < 0 ? 1 : 0;
}
