/* bench.c: the cost of one step of the generated law "@LAW@" (qpsteer @VERSION@).
 *
 * Usage: ./bench [STATES_FILE [REPEATS]]. STATES_FILE holds rows of @PU@N angles (rad) and 3 torques
 * (N m) as raw little-endian doubles; without it, 300 states of a fixed pseudo-random walk are used.
 * Each state is stepped REPEATS times (default 2000); the mean per state is one sample. Prints
 * "states S repeats R median_ns X p99_ns Y checksum C".
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "@PREFIX@steer.h"

#define ROW (@PU@N + 3)
#define MAX_STATES 100000

static double states[MAX_STATES][ROW];
static double samples[MAX_STATES];

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    long s, count = 0, repeats = argc > 2 ? atol(argv[2]) : 2000;
    double checksum = 0.0;
    if (argc > 1) {
        FILE *f = fopen(argv[1], "rb");
        if (!f) {
            fprintf(stderr, "bench: cannot open %s\n", argv[1]);
            return 2;
        }
        while (count < MAX_STATES && fread(states[count], sizeof(double), ROW, f) == ROW) ++count;
        fclose(f);
    } else {
        unsigned long x = 12345;
        for (count = 0; count < 300; ++count) {
            int j;
            for (j = 0; j < ROW; ++j) {
                x = x * 6364136223846793005UL + 1442695040888963407UL;
                states[count][j] = ((double)(x >> 11) / 9007199254740992.0 - 0.5) * (j < @PU@N ? 6.0 : 2.0);
            }
        }
    }
    if (count == 0 || repeats < 1) {
        fprintf(stderr, "bench: no states or no repeats\n");
        return 2;
    }
    for (s = 0; s < count; ++s) {
        double theta_dot[@PU@N];
        @PREFIX@info info;
        long r;
        double t0 = now_ns();
        for (r = 0; r < repeats; ++r) {
            @PREFIX@rates(states[s], states[s] + @PU@N, 0.0, theta_dot, &info);
            checksum += theta_dot[0];
        }
        samples[s] = (now_ns() - t0) / (double)repeats;
    }
    qsort(samples, (size_t)count, sizeof(double), cmp);
    printf("states %ld repeats %ld median_ns %.1f p99_ns %.1f checksum %.6g\n", count, repeats,
        samples[count / 2], samples[(long)floor(0.99 * (double)(count - 1))], checksum);
    return 0;
}
