/* Counting wrappers for malloc, calloc, realloc and free (link with
 * -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free): a test aid that proves a hot loop
 * allocates nothing. Set `counting = 1` around the code under test and read `n_alloc`.
 * Included only by the test builds of the evaluators; never part of the library. */
#ifndef WDPSS_MALLOC_COUNT_H
#define WDPSS_MALLOC_COUNT_H

#include <stddef.h>

static long n_alloc = 0;
static int counting = 0;
void *__real_malloc(size_t size);
void *__real_calloc(size_t count, size_t size);
void *__real_realloc(void *ptr, size_t size);
void __real_free(void *ptr);
void *__wrap_malloc(size_t size);
void *__wrap_calloc(size_t count, size_t size);
void *__wrap_realloc(void *ptr, size_t size);
void __wrap_free(void *ptr);
void *__wrap_malloc(size_t size)
{
    n_alloc += counting;
    return __real_malloc(size);
}
void *__wrap_calloc(size_t count, size_t size)
{
    n_alloc += counting;
    return __real_calloc(count, size);
}
void *__wrap_realloc(void *ptr, size_t size)
{
    n_alloc += counting;
    return __real_realloc(ptr, size);
}
void __wrap_free(void *ptr)
{
    n_alloc += counting && ptr != NULL;
    __real_free(ptr);
}

#endif
