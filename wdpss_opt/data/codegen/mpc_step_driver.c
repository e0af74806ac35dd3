/* mpc_step_driver.c: the whole MPC step on records from standard input (a pipe or a file).
 * (Copied by wdpss_opt.codegen.mpc_step; do not edit, regenerate instead.)
 *
 *   mpc_step_driver [-e EPS] [-n MAX_ITER] TABLE_FILE
 *
 * TABLE_FILE: the reference table (reference.bin: MPC_STEP_N_GRID x MPC_STEP_REF_COLS native
 * doubles, see mpc_step.h), read once into a static buffer. Then, per input record of
 * MPC_STEP_RECORD_IN doubles on standard input
 *     t, X[6], Xd[6], w[6]
 * one call of mpc_step and one output record of MPC_STEP_RECORD_OUT doubles on standard output,
 * flushed at once (so a simulator can run the loop closed through a pipe):
 *     rc, qp_status, iterations, refreshed, bad_field, grid_index, step_ns, tau[N_WIRES]
 * (step_ns: wall-clock nanoseconds of the mpc_step call, CLOCK_MONOTONIC). A bad record (NaN,
 * a negative time) gives rc MPC_STEP_BAD_INPUT and bad_field, and the driver goes on.
 *   -e EPS        eps_abs = eps_rel = EPS (osqp_update_settings) before the first record
 *                 (refused by a step generated with qp="riccati": it is exact)
 *   -n MAX_ITER   max_iter = MAX_ITER, likewise (riccati: the cap on Riccati passes)
 * Built as mpc_step_driver_malloc, every malloc / calloc / realloc / free made inside mpc_step
 * is counted and reported on standard error ("records R allocations A"); a record whose time is
 * exactly -1e300 makes one malloc and one free there instead of a step (the counter's test).
 */
#define _POSIX_C_SOURCE 199309L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mpc_step.h"
#if !MPC_STEP_QP_RICCATI
#include "osqp.h"
#include "wdpss_mpc_workspace.h"
#define MPC_DRIVER_OSQP 1
#endif
#include "mpc_driver.h"

static double table[(size_t)MPC_STEP_N_GRID * MPC_STEP_REF_COLS];
static double rec[MPC_STEP_RECORD_IN];
static double out[MPC_STEP_RECORD_OUT];

#ifdef MPC_STEP_COUNT_MALLOC
#include "malloc_count.h"
static void *volatile kept;
#endif

static int usage(const char *prog)
{
    fprintf(stderr, "usage: %s [-e EPS] [-n MAX_ITER] TABLE_FILE\n", prog);
    return 2;
}

static int load_table(const char *path)
{
    FILE *fh = fopen(path, "rb");
    size_t want = (size_t)MPC_STEP_N_GRID * MPC_STEP_REF_COLS, got;
    int extra;
    if (fh == NULL) {
        fprintf(stderr, "error: cannot open the reference table %s\n", path);
        return 2;
    }
    got = fread(table, sizeof(double), want, fh);
    extra = fgetc(fh);
    fclose(fh);
    if (got != want || extra != EOF) {
        fprintf(stderr, "error: %s is not a reference table of %d x %d doubles\n", path,
                MPC_STEP_N_GRID, MPC_STEP_REF_COLS);
        return 2;
    }
    if (mpc_step_init(table, MPC_STEP_N_GRID) != MPC_STEP_OK) {
        fprintf(stderr, "error: the reference table %s holds a value that is not finite\n", path);
        return 2;
    }
    return 0;
}

int main(int argc, char **argv)
{
    const char *path = NULL;
    double eps = 0.0;
    long max_iter = 0, records = 0;
    size_t got;
    int i;
    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "-e") == 0 && i + 1 < argc) {
            eps = atof(argv[++i]);
        } else if (strcmp(argv[i], "-n") == 0 && i + 1 < argc) {
            max_iter = atol(argv[++i]);
        } else if (argv[i][0] == '-' || path != NULL) {
            return usage(argv[0]);
        } else {
            path = argv[i];
        }
    }
    if (path == NULL) {
        return usage(argv[0]);
    }
#if MPC_STEP_QP_RICCATI
    if (eps > 0) {
        fprintf(stderr, "error: -e: the Riccati active-set solver has no tolerance\n");
        return 2;
    }
    if (max_iter > 0 && mpc_step_set_max_iter(max_iter) != MPC_STEP_OK) {
        fprintf(stderr, "error: max_iter %ld refused\n", max_iter);
        return 2;
    }
#else
    if ((eps > 0 || max_iter > 0) && mpc_osqp_settings(&wdpss_mpc_solver, eps, max_iter) != 0) {
        return 2;
    }
#endif
    if (load_table(path) != 0) {
        return 2;
    }
    while ((got = fread(rec, sizeof(double), MPC_STEP_RECORD_IN, stdin)) == MPC_STEP_RECORD_IN) {
        mpc_step_info info;
        double t0, t1;
        int rc;
#ifdef MPC_STEP_COUNT_MALLOC
        counting = 1;
        if (rec[0] == -1e300) {
            kept = malloc(16);
            free(kept);
            counting = 0;
            ++records;
            memset(out, 0, sizeof out);
            fwrite(out, sizeof(double), MPC_STEP_RECORD_OUT, stdout);
            fflush(stdout);
            continue;
        }
#endif
        t0 = mpc_now_ns();
        rc = mpc_step(rec[0], rec + 1, rec + 7, rec + 13, out + MPC_STEP_OUT_HEADER, &info);
        t1 = mpc_now_ns();
#ifdef MPC_STEP_COUNT_MALLOC
        counting = 0;
#endif
        out[0] = (double)rc;
        out[1] = (double)info.qp_status;
        out[2] = (double)info.iterations;
        out[3] = (double)info.refreshed;
        out[4] = (double)info.bad_field;
        out[5] = (double)info.grid_index;
        out[6] = t1 - t0;
        fwrite(out, sizeof(double), MPC_STEP_RECORD_OUT, stdout);
        fflush(stdout);
        ++records;
    }
    if (got != 0) {
        fprintf(stderr, "error: record %ld is incomplete (%lu of %d numbers)\n", records + 1,
                (unsigned long)got, MPC_STEP_RECORD_IN);
        return 2;
    }
#ifdef MPC_STEP_COUNT_MALLOC
    fprintf(stderr, "records %ld allocations %ld\n", records, n_alloc);
#else
    fprintf(stderr, "records %ld\n", records);
#endif
    return 0;
}
