/* wdpss_eval.c: batch evaluator, to check a build of this library against Python.
 *
 *   ./wdpss_eval FUNCTION < inputs.bin > outputs.bin
 *
 * Input: records of native doubles, each the concatenated inputs of FUNCTION. Output: per
 * record, the return code (as a double) followed by the concatenated outputs. FUNCTION and its
 * record layout (n = WDPSS_N_WIRES):
 *   lengths                X(6)                          -> rc, l(n)
 *   structure_matrix       X(6)                          -> rc, A(6n)
 *   lengths_and_structure  X(6)                          -> rc, l(n), A(6n)
 *   length_jacobian        X(6)                          -> rc, J(6n)
 *   gravity_wrench         X(6)                          -> rc, w_grav(6)
 *   forward_dynamics       X(6), Xd(6), tau(n), w_ext(6) -> rc, Xdd(6)
 *   tensions               X(6), Xd(6), tau(n), w_ext(6) -> rc, t(n)
 *   distribute             X(6), w_ext(6)                -> rc, wire, l(n), t(n), res, margin, obj
 *   box_qp                 M(6n), b(6), t_min(n), t_max(n), t_ref(n), W(n)
 *                                                        -> rc, wire, t(n), res, margin, obj
 *   pd_step                see wdpss.h (inputs of wdpss_pd_step) -> rc, outputs
 *   aero_wrench            X(6), Xd(6), V(1)             -> rc, w_aero(6) (if WDPSS_HAS_AERO)
 *   malloc_selftest        X(6)                          -> rc (one malloc + one free each)
 * Built as wdpss_eval_malloc (make wdpss_eval_malloc), every malloc / calloc / realloc / free
 * made by this library while evaluating is counted (link-time wrapping) and the count is printed
 * on standard error as "allocations N" (malloc_selftest proves the counter works).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wdpss.h"

#define NW WDPSS_N_WIRES
#define MAXIO (16 * NW * NW + 64)

#ifdef WDPSS_COUNT_MALLOC
#include "malloc_count.h"
#endif

static void *volatile kept = NULL;

typedef int (*eval_fn)(const double *in, double *out);

static int ev_lengths(const double *in, double *out) { return wdpss_lengths(in, out); }
static int ev_structure(const double *in, double *out)
{
    return wdpss_structure_matrix(in, out);
}
static int ev_lengths_structure(const double *in, double *out)
{
    return wdpss_lengths_and_structure(in, out, out + NW);
}
static int ev_jacobian(const double *in, double *out) { return wdpss_length_jacobian(in, out); }
static int ev_gravity(const double *in, double *out) { return wdpss_gravity_wrench(in, out); }
static int ev_fdyn(const double *in, double *out)
{
    return wdpss_forward_dynamics(in, in + 6, in + 12, in + 12 + NW, out);
}
static int ev_tensions(const double *in, double *out)
{
    return wdpss_tensions(in, in + 6, in + 12, in + 12 + NW, out);
}
static void put_info(const wdpss_qp_info *info, double *wire, double *tail)
{
    *wire = info->wire;
    tail[0] = info->residual;
    tail[1] = info->margin;
    tail[2] = info->objective;
}
static int ev_distribute(const double *in, double *out)
{
    wdpss_qp_info info;
    int rc = wdpss_distribute(in, in + 6, out + 1, out + 1 + NW, &info);
    put_info(&info, out, out + 1 + 2 * NW);
    return rc;
}
static int ev_box_qp(const double *in, double *out)
{
    wdpss_qp_info info;
    const double *b = in + 6 * NW, *lo = b + 6, *hi = lo + NW, *ref = hi + NW, *W = ref + NW;
    int rc = wdpss_box_qp(in, b, lo, hi, ref, W, out + 1, &info);
    put_info(&info, out, out + 1 + NW);
    return rc;
}
static int ev_malloc_selftest(const double *in, double *out)
{
    (void)in;
    (void)out;
    void *p = malloc(16);
    kept = p; /* a volatile store: the compiler cannot drop the malloc / free pair */
    free(p);
    return p == NULL;
}
#ifdef WDPSS_HAS_AERO
static int ev_aero(const double *in, double *out)
{
    return wdpss_aero_wrench(in, in + 6, in + 12, out);
}
#endif
#ifdef WDPSS_PD_STEP_N_IN
static int ev_pd_step(const double *in, double *out) { return wdpss_pd_step_flat(in, out); }
#endif

typedef struct {
    const char *name;
    eval_fn fn;
    int n_in, n_out;
} entry;

static const entry table[] = {
    {"lengths", ev_lengths, 6, NW},
    {"structure_matrix", ev_structure, 6, 6 * NW},
    {"lengths_and_structure", ev_lengths_structure, 6, 7 * NW},
    {"length_jacobian", ev_jacobian, 6, 6 * NW},
    {"gravity_wrench", ev_gravity, 6, 6},
    {"forward_dynamics", ev_fdyn, 18 + NW, 6},
    {"tensions", ev_tensions, 18 + NW, NW},
    {"distribute", ev_distribute, 12, 4 + 2 * NW},
    {"box_qp", ev_box_qp, 10 * NW + 6, 4 + NW},
    {"malloc_selftest", ev_malloc_selftest, 6, 0},
#ifdef WDPSS_HAS_AERO
    {"aero_wrench", ev_aero, 13, 6},
#endif
#ifdef WDPSS_PD_STEP_N_IN
    {"pd_step", ev_pd_step, WDPSS_PD_STEP_N_IN, WDPSS_PD_STEP_N_OUT},
#endif
};

int main(int argc, char **argv)
{
    double in[MAXIO], out[MAXIO + 1];
    const entry *e = NULL;
    size_t k;
    long records = 0;
    if (argc != 2) {
        fprintf(stderr, "usage: %s FUNCTION < inputs.bin > outputs.bin\n", argv[0]);
        return 2;
    }
    for (k = 0; k < sizeof table / sizeof table[0]; ++k) {
        if (strcmp(argv[1], table[k].name) == 0) {
            e = &table[k];
        }
    }
    if (e == NULL) {
        fprintf(stderr, "error: unknown function '%s'\n", argv[1]);
        return 2;
    }
    while (fread(in, sizeof(double), (size_t)e->n_in, stdin) == (size_t)e->n_in) {
        int rc;
        memset(out, 0, sizeof out);
#ifdef WDPSS_COUNT_MALLOC
        counting = 1;
#endif
        rc = e->fn(in, out + 1);
#ifdef WDPSS_COUNT_MALLOC
        counting = 0;
#endif
        out[0] = rc;
        fwrite(out, sizeof(double), (size_t)e->n_out + 1, stdout);
        ++records;
    }
#ifdef WDPSS_COUNT_MALLOC
    fprintf(stderr, "records %ld allocations %ld\n", records, n_alloc);
#else
    fprintf(stderr, "records %ld\n", records);
#endif
    return 0;
}
