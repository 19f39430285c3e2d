/*
 * The C floor of the peer benchmark (bench/peers/README.md): the scenario of peers.toml written
 * as a plain fixed-step RK4 loop, the way one would write it by hand.
 *
 * State of the closed loop: plant x (2), reference model x_m (2), MRAC parameters F (2), K (1).
 *   u    = F x + K r
 *   x'   = A_i x + b u                  i: plant region (x1 <= 0.1 -> 1, else 2)
 *   x_m' = A_mj x_m + b_m r             j: reference-model region (x_m1 <= 0.1 -> 1, else 2)
 *   s    = b_m^T P_i e,  e = x_m - x
 *   F'   = s x^T,  K' = s r             (projected onto [-100, 100], never reached)
 *
 * Two region semantics (--semantics):
 *   stage  : i, j (and P_i) are chosen from the state of each RK4 stage, and r = r(t) at the
 *            stage's time (+1 for t <= 20, -1 after): the loop one writes first, and the one
 *            that gave the reference figures of bench/peers/README.md;
 *   frozen : i, j are chosen at the sample t_k and r = r(t_k+) (+1 before t = 20, -1 from the
 *            step that starts at t = 20), all three held over the step: pwlctl's joint_rk4.
 *
 * Usage: peers_c [--semantics stage|frozen] [--repeats R] [--plants N] [--seed S]
 *                [--spread W] [--trace FILE]
 * Prints one JSON object: the nominal MSE of e1, e2 over the 4001 samples, the median wall and
 * CPU time of one 40 s simulation over R repeats, and the Monte Carlo batch (N plants, one thread, the two
 * a21 entries scaled by 1 + U(-W, W) drawn from SplitMix64 seeded with seed + k for plant k).
 *
 * Build: gcc -O2 -o peers_c peers.c -lm
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define DT 0.01
#define STEPS 4000
#define T_SWITCH 20.0
#define THRESHOLD 0.1
#define BOUND 100.0

typedef struct {
    double a21[2], a22[2], b2[2]; /* last rows of A_1, A_2 and b_1, b_2 (first rows: [0 1], 0) */
} Plant;

static const double AM21[2] = {-10.0, -5.0}, AM22[2] = {-5.0, -5.0}, BM2 = 2.0;
/* P_i = [[3, 1], [1, p22_i]]; b_m = [0, 2], so s = 2 (P_i e)_2 = 2 (e1 + p22_i e2). */
static const double P22[2] = {1.0, 2.0};

/* y = (x1, x2, xm1, xm2, F1, F2, K) */
enum { NS = 7 };

static double project(double v, double raw) {
    if ((v >= BOUND && raw > 0.0) || (v <= -BOUND && raw < 0.0)) return 0.0;
    return raw;
}

static void deriv(const Plant *p, const double *y, double r, int ip, int jm, double *dy) {
    double u = y[4] * y[0] + y[5] * y[1] + y[6] * r;
    double e1 = y[2] - y[0], e2 = y[3] - y[1];
    double s = BM2 * (e1 + P22[ip] * e2);
    dy[0] = y[1];
    dy[1] = p->a21[ip] * y[0] + p->a22[ip] * y[1] + p->b2[ip] * u;
    dy[2] = y[3];
    dy[3] = AM21[jm] * y[2] + AM22[jm] * y[3] + BM2 * r;
    dy[4] = project(y[4], s * y[0]);
    dy[5] = project(y[5], s * y[1]);
    dy[6] = project(y[6], s * r);
}

static int region(double v) { return v <= THRESHOLD ? 0 : 1; }

/* r(t): +1 for t <= 20, -1 after. */
static double r_of(double t) { return t <= T_SWITCH ? 1.0 : -1.0; }

static double clamp(double v) { return v < -BOUND ? -BOUND : (v > BOUND ? BOUND : v); }

/* One 40 s run; returns the MSE of e1, e2 over the 4001 samples. Optional trace to f. */
static void simulate(const Plant *p, int per_stage, double mse[2], FILE *f) {
    double y[NS] = {0}, k1[NS], k2[NS], k3[NS], k4[NS], z[NS];
    double s1 = 0.0, s2 = 0.0;
    for (int k = 0;; k++) {
        double t = k * DT;
        double e1 = y[2] - y[0], e2 = y[3] - y[1];
        s1 += e1 * e1;
        s2 += e2 * e2;
        if (f) fprintf(f, "%.17g,%.17g,%.17g,%.17g,%.17g\n", t, y[0], y[1], y[2], y[3]);
        if (k == STEPS) break;
        /* frozen: r(t_k+); stage: r(t) at each stage's time (at_break "left" at t = 20). */
        double r = per_stage ? r_of(t) : (t >= T_SWITCH ? -1.0 : 1.0);
        int ip = region(y[0]), jm = region(y[2]);
        deriv(p, y, r, ip, jm, k1);
        for (int m = 0; m < NS; m++) z[m] = y[m] + 0.5 * DT * k1[m];
        if (per_stage) { ip = region(z[0]); jm = region(z[2]); r = r_of(t + 0.5 * DT); }
        deriv(p, z, r, ip, jm, k2);
        for (int m = 0; m < NS; m++) z[m] = y[m] + 0.5 * DT * k2[m];
        if (per_stage) { ip = region(z[0]); jm = region(z[2]); }
        deriv(p, z, r, ip, jm, k3);
        for (int m = 0; m < NS; m++) z[m] = y[m] + DT * k3[m];
        if (per_stage) { ip = region(z[0]); jm = region(z[2]); r = r_of(t + DT); }
        deriv(p, z, r, ip, jm, k4);
        for (int m = 0; m < NS; m++)
            y[m] += DT / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
        for (int m = 4; m < NS; m++) y[m] = clamp(y[m]);
    }
    mse[0] = s1 / (STEPS + 1);
    mse[1] = s2 / (STEPS + 1);
}

/* SplitMix64 (Steele, Lea & Flood 2014), the generator pwlctl's robustness study uses. */
static uint64_t splitmix(uint64_t *s) {
    uint64_t z = (*s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static double uniform(uint64_t *s, double lo, double hi) {
    return lo + (hi - lo) * ((double)(splitmix(s) >> 11) / 9007199254740992.0);
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double clock_s(clockid_t id) {
    struct timespec ts;
    clock_gettime(id, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double now(void) { return clock_s(CLOCK_MONOTONIC); }

/* CPU time of this process: what a run costs whatever else the machine is doing. */
static double cpu(void) { return clock_s(CLOCK_PROCESS_CPUTIME_ID); }

static double median_of(double *v, long n) {
    qsort(v, (size_t)n, sizeof(double), cmp);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void fail(const char *msg, const char *arg) {
    fprintf(stderr, "error: %s%s\n", msg, arg ? arg : "");
    exit(2);
}

static long parse_long(const char *s, const char *what) {
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end != '\0' || v < 0) fail(what, s);
    return v;
}

int main(int argc, char **argv) {
    int per_stage = 1;
    long repeats = 200, plants = 1000;
    uint64_t seed = 1;
    double spread = 0.2;
    const char *trace = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (i + 1 >= argc) fail("missing value after ", a);
        const char *v = argv[++i];
        if (!strcmp(a, "--semantics")) {
            if (!strcmp(v, "stage")) per_stage = 1;
            else if (!strcmp(v, "frozen")) per_stage = 0;
            else fail("--semantics must be stage or frozen, found ", v);
        } else if (!strcmp(a, "--repeats")) {
            repeats = parse_long(v, "--repeats must be a non-negative integer, found ");
        } else if (!strcmp(a, "--plants")) {
            plants = parse_long(v, "--plants must be a non-negative integer, found ");
        } else if (!strcmp(a, "--seed")) {
            seed = (uint64_t)parse_long(v, "--seed must be a non-negative integer, found ");
        } else if (!strcmp(a, "--spread")) {
            char *end;
            spread = strtod(v, &end);
            if (*v == '\0' || *end != '\0' || !(spread >= 0.0 && spread < 1.0))
                fail("--spread must be a number in [0, 1), found ", v);
        } else if (!strcmp(a, "--trace")) {
            trace = v;
        } else {
            fail("unknown option ", a);
        }
    }
    const Plant nominal = {{8.0, 2.0}, {-4.0, -4.0}, {8.0, 8.0}};
    double mse[2];
    if (trace) {
        FILE *f = fopen(trace, "w");
        if (!f) fail("cannot write ", trace);
        fprintf(f, "t,x1,x2,xm1,xm2\n");
        simulate(&nominal, per_stage, mse, f);
        fclose(f);
    }
    simulate(&nominal, per_stage, mse, NULL);

    size_t cap = (size_t)(repeats > 0 ? repeats : 1);
    double *times = malloc(sizeof(double) * cap), *cpus = malloc(sizeof(double) * cap);
    if (!times || !cpus) fail("out of memory", NULL);
    double sink = 0.0, m[2];
    for (long r = 0; r < repeats; r++) {
        double t0 = now(), c0 = cpu();
        simulate(&nominal, per_stage, m, NULL);
        times[r] = now() - t0;
        cpus[r] = cpu() - c0;
        sink += m[0];
    }
    double median = 0.0, median_cpu = 0.0;
    if (repeats > 0) {
        median = median_of(times, repeats);
        median_cpu = median_of(cpus, repeats);
    }

    double batch_mean[2] = {0.0, 0.0}, t_batch = 0.0, c_batch = 0.0;
    if (plants > 0) {
        double t0 = now(), c0 = cpu();
        for (long k = 0; k < plants; k++) {
            uint64_t s = seed + (uint64_t)k;
            Plant p = nominal;
            p.a21[0] *= 1.0 + uniform(&s, -spread, spread);
            p.a21[1] *= 1.0 + uniform(&s, -spread, spread);
            simulate(&p, per_stage, m, NULL);
            batch_mean[0] += m[0];
            batch_mean[1] += m[1];
        }
        t_batch = now() - t0;
        c_batch = cpu() - c0;
        batch_mean[0] /= plants;
        batch_mean[1] /= plants;
    }
    /* JSON has no NaN: a quantity that was not measured (--repeats 0, --plants 0) is null. */
    char t_single[32] = "null", c_single[32] = "null", rate[32] = "null", c_rate[32] = "null";
    if (repeats > 0) {
        snprintf(t_single, sizeof t_single, "%.6e", median);
        snprintf(c_single, sizeof c_single, "%.6e", median_cpu);
    }
    if (plants > 0) {
        snprintf(rate, sizeof rate, "%.6e", plants / t_batch);
        snprintf(c_rate, sizeof c_rate, "%.6e", plants / c_batch);
    }
    printf("{\"peer\": \"c\", \"semantics\": \"%s\", \"mse\": [%.17g, %.17g], "
           "\"time_per_sim_s\": %s, \"cpu_per_sim_s\": %s, \"repeats\": %ld, "
           "\"plants\": %ld, \"batch_s\": %.6e, \"sims_per_s\": %s, "
           "\"sims_per_cpu_s\": %s, \"batch_mean_mse\": [%.17g, %.17g], \"check\": %.3g}\n",
           per_stage ? "stage" : "frozen", mse[0], mse[1], t_single, c_single, repeats, plants,
           t_batch, rate, c_rate, batch_mean[0], batch_mean[1],
           repeats > 0 ? sink / repeats : 0.0);
    free(times);
    free(cpus);
    return 0;
}
