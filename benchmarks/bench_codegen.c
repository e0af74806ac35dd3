/* bench_codegen.c: timing harness for the generated WDPSS C library (compiled by
 * bench_codegen.py against a freshly generated folder).
 *
 *   ./bench_codegen DATA_FILE SECONDS
 *
 * DATA_FILE holds records of 38 native doubles: X(6), w_ext(6), Xd(6), tau(8), X_ref(6),
 * Xd_ref(6). Every function is run over all records, repeatedly, for about SECONDS per function;
 * three such runs give the time per call. Prints lines "name value...":
 * "<function>_ns median min max" (ns per call over the three runs), "<solver>_maxdiff" (N, largest tension difference to the exact
 * polygon solver), "<solver>_fail" (records it did not solve although the polygon solver did)
 * and "checksum" (keeps the compiler from dropping the work).
 *
 * Optional alternatives for the tension solve, each given the same A and b:
 *   -DWITH_OSQP  OSQP's generated code (parameters='matrices', prefix 'tqp_'): update of the
 *                matrix values and bounds, then osqp_solve (warm-started from the previous pose)
 *   -DWITH_QRQP  CasADi's qrqp (active set) generated as a C function 'tqp_qrqp'
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "wdpss.h"

#ifdef WITH_OSQP
#include "osqp.h"
#include "tqp_workspace.h"
#endif
#ifdef WITH_QRQP
#include "tqp_qrqp.h"
#endif

#define NW WDPSS_N_WIRES
#define REC 38

static int n_rec;
static double *data; /* n_rec x REC */
static double *A_all, *b_all, *t_poly;
static int *ok_poly;
static volatile double sink;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static const double *rec(int k) { return data + (size_t)k * REC; }

/* ---- the functions timed, one record each ------------------------------------------------ */
static void f_lengths(int k)
{
    double l[NW];
    wdpss_lengths(rec(k), l);
    sink += l[0];
}
static void f_lengths_structure(int k)
{
    double l[NW], A[6 * NW];
    wdpss_lengths_and_structure(rec(k), l, A);
    sink += l[0] + A[47];
}
static void f_fdyn(int k)
{
    const double *r = rec(k);
    double Xdd[6];
    wdpss_forward_dynamics(r, r + 12, r + 18, r + 6, Xdd);
    sink += Xdd[5];
}
static void f_box_qp(int k)
{
    double t[NW];
    wdpss_box_qp(A_all + 6 * NW * k, b_all + 6 * k, wdpss_tension_min, wdpss_tension_max, NULL,
                 NULL, t, NULL);
    sink += t[0];
}
static void f_distribute(int k)
{
    double l[NW], t[NW];
    wdpss_distribute(rec(k), rec(k) + 6, l, t, NULL);
    sink += t[0] + l[0];
}
static void f_pd_law(int k)
{
    const double *r = rec(k);
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double tau0[NW], tp[NW], JT[6 * NW];
    wdpss_pd_law(r, r + 12, r + 26, r + 32, zero, tau0, tp, JT);
    sink += tau0[0];
}
static void f_pd_step(int k)
{
    const double *r = rec(k);
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double tau[NW];
    wdpss_pd_step(r, r + 12, r + 26, r + 32, zero, tau, NULL, NULL, NULL);
    sink += tau[0];
}

#ifdef WITH_OSQP
/* OSQP form: min 1/2 t't - t_ref't, l <= [A; I] t <= u, CSC by columns: 6 rows of A, then 1. */
static double osqp_t[NW];
static int osqp_solve_one(int k)
{
    OSQPFloat Ax[7 * NW], l[6 + NW], u[6 + NW];
    int i, j;
    for (j = 0; j < NW; ++j) {
        for (i = 0; i < 6; ++i) {
            Ax[7 * j + i] = A_all[6 * NW * k + i + 6 * j];
        }
        Ax[7 * j + 6] = 1.0;
        l[6 + j] = wdpss_tension_min[j];
        u[6 + j] = wdpss_tension_max[j];
    }
    for (i = 0; i < 6; ++i) {
        l[i] = u[i] = b_all[6 * k + i];
    }
    osqp_update_data_mat(&tqp_solver, NULL, NULL, 0, Ax, NULL, 7 * NW);
    osqp_update_data_vec(&tqp_solver, NULL, l, u);
    osqp_solve(&tqp_solver);
    for (j = 0; j < NW; ++j) {
        osqp_t[j] = tqp_solver.solution->x[j];
    }
    return tqp_solver.info->status_val == OSQP_SOLVED;
}
static void f_osqp(int k)
{
    osqp_solve_one(k);
    sink += osqp_t[0];
}
#endif

#ifdef WITH_QRQP
static double qrqp_t[NW];
static casadi_int qr_iw[tqp_qrqp_SZ_IW + 1];
static casadi_real qr_w[tqp_qrqp_SZ_W + 1];
static int qr_mem;
static int qrqp_solve_one(int k)
{
    static double H[NW * NW], g[NW], lba[6], x0[NW], lam_x0[NW], lam_a0[6];
    const casadi_real *arg[tqp_qrqp_SZ_ARG + 1];
    casadi_real *res[tqp_qrqp_SZ_RES + 1];
    double cost, lam_a[6], lam_x[NW];
    int j, ok = 1;
    for (j = 0; j < NW; ++j) {
        H[j + NW * j] = 1.0;
        g[j] = -0.5 * (wdpss_tension_min[j] + wdpss_tension_max[j]);
    }
    memcpy(lba, b_all + 6 * k, sizeof lba);
    arg[0] = H;
    arg[1] = g;
    arg[2] = A_all + 6 * NW * k;
    arg[3] = lba;
    arg[4] = lba;
    arg[5] = wdpss_tension_min;
    arg[6] = wdpss_tension_max;
    arg[7] = x0;
    arg[8] = lam_x0;
    arg[9] = lam_a0;
    for (j = 10; j < tqp_qrqp_SZ_ARG; ++j) {
        arg[j] = NULL; /* second-order cone data: none */
    }
    res[0] = qrqp_t;
    res[1] = &cost;
    res[2] = lam_a;
    res[3] = lam_x;
    if (tqp_qrqp(arg, res, qr_iw, qr_w, qr_mem) != 0) {
        ok = 0;
    }
    for (j = 0; j < NW; ++j) {
        if (!(qrqp_t[j] >= wdpss_tension_min[j] - 1e-6
              && qrqp_t[j] <= wdpss_tension_max[j] + 1e-6)) {
            ok = 0;
        }
    }
    return ok;
}
static void f_qrqp(int k)
{
    qrqp_solve_one(k);
    sink += qrqp_t[0];
}
#endif

/* ---- timing ------------------------------------------------------------------------------ */
/* Three runs of at least `seconds` each over all records; ns per call: median, min, max. */
static void time_ns(const char *name, void (*fn)(int), double seconds)
{
    double per[3], tmp;
    int run;
    for (run = 0; run < 3; ++run) {
        long calls = 0;
        double t0 = now(), t1;
        do {
            int k;
            for (k = 0; k < n_rec; ++k) {
                fn(k);
            }
            calls += n_rec;
            t1 = now();
        } while (t1 - t0 < seconds);
        per[run] = 1e9 * (t1 - t0) / (double)calls;
    }
    for (run = 0; run < 2; ++run) { /* sort 3 values */
        int j;
        for (j = 0; j < 2 - run; ++j) {
            if (per[j] > per[j + 1]) {
                tmp = per[j];
                per[j] = per[j + 1];
                per[j + 1] = tmp;
            }
        }
    }
    printf("%s_ns %.2f %.2f %.2f\n", name, per[1], per[0], per[2]);
}

static int load(const char *path)
{
    FILE *fh = fopen(path, "rb");
    long size;
    if (fh == NULL) {
        return 0;
    }
    fseek(fh, 0, SEEK_END);
    size = ftell(fh);
    fseek(fh, 0, SEEK_SET);
    n_rec = (int)(size / (long)(REC * sizeof(double)));
    data = malloc((size_t)n_rec * REC * sizeof(double));
    if (data == NULL || fread(data, sizeof(double), (size_t)n_rec * REC, fh)
                            != (size_t)n_rec * REC) {
        fclose(fh);
        return 0;
    }
    fclose(fh);
    return n_rec > 0;
}

static void compare(const char *name, int (*solve)(int), const double *t)
{
    double maxdiff = 0.0;
    int k, j, fail = 0;
    for (k = 0; k < n_rec; ++k) {
        if (!ok_poly[k]) {
            continue;
        }
        if (!solve(k)) {
            ++fail;
            continue;
        }
        for (j = 0; j < NW; ++j) {
            maxdiff = fmax(maxdiff, fabs(t[j] - t_poly[NW * k + j]));
        }
    }
    printf("%s_maxdiff %.3e\n%s_fail %d\n", name, maxdiff, name, fail);
}

int main(int argc, char **argv)
{
    double seconds;
    int k, i, n_ok = 0;
    if (argc != 3 || !load(argv[1])) {
        fprintf(stderr, "usage: %s DATA_FILE SECONDS (38 doubles per record)\n", argv[0]);
        return 2;
    }
    seconds = atof(argv[2]);
    A_all = malloc((size_t)n_rec * 6 * NW * sizeof(double));
    b_all = malloc((size_t)n_rec * 6 * sizeof(double));
    t_poly = malloc((size_t)n_rec * NW * sizeof(double));
    ok_poly = malloc((size_t)n_rec * sizeof(int));
    if (A_all == NULL || b_all == NULL || t_poly == NULL || ok_poly == NULL) {
        return 2;
    }
    for (k = 0; k < n_rec; ++k) {
        double l[NW], wg[6];
        wdpss_lengths_and_structure(rec(k), l, A_all + 6 * NW * k);
        wdpss_gravity_wrench(rec(k), wg);
        for (i = 0; i < 6; ++i) {
            b_all[6 * k + i] = -(wg[i] + rec(k)[6 + i]);
        }
        ok_poly[k] = wdpss_box_qp(A_all + 6 * NW * k, b_all + 6 * k, wdpss_tension_min,
                                  wdpss_tension_max, NULL, NULL, t_poly + NW * k, NULL)
                     == WDPSS_OK;
        n_ok += ok_poly[k];
    }
    printf("records %d\nfeasible %d\n", n_rec, n_ok);
    time_ns("lengths", f_lengths, seconds);
    time_ns("lengths_and_structure", f_lengths_structure, seconds);
    time_ns("forward_dynamics", f_fdyn, seconds);
    time_ns("box_qp", f_box_qp, seconds);
    time_ns("distribute", f_distribute, seconds);
    time_ns("pd_law", f_pd_law, seconds);
    time_ns("pd_step", f_pd_step, seconds);
#ifdef WITH_OSQP
    compare("osqp", osqp_solve_one, osqp_t);
    time_ns("osqp", f_osqp, seconds);
#endif
#ifdef WITH_QRQP
    qr_mem = tqp_qrqp_checkout();
    compare("qrqp", qrqp_solve_one, qrqp_t);
    time_ns("qrqp", f_qrqp, seconds);
    tqp_qrqp_release(qr_mem);
#endif
    printf("checksum %.6e\n", (double)sink);
    return 0;
}
