// A parallel loop over independent jobs (see parallel.h).
#include "parallel.h"

#include <pthread.h>
#include <stdbool.h>

typedef struct loop {
    void (*fn)(void *ctx, int w, int k);
    void *ctx;
    int n, next;
    pthread_mutex_t lock;
} loop;

typedef struct loop_arg {
    loop *l;
    int w;
} loop_arg;

int tb_parallel_threads(int threads, int n)
{
    int nt = threads < 1 ? 1 : threads > TB_PARALLEL_MAX ? TB_PARALLEL_MAX : threads;
    return nt > n ? (n > 0 ? n : 1) : nt;
}

static void *loop_worker(void *arg)
{
    const loop_arg *a = arg;
    loop *l = a->l;
    for (;;) {
        pthread_mutex_lock(&l->lock);
        int k = l->next < l->n ? l->next++ : -1;
        pthread_mutex_unlock(&l->lock);
        if (k < 0) return NULL;
        l->fn(l->ctx, a->w, k);
    }
}

void tb_parallel_for(int n, int threads, void (*fn)(void *ctx, int w, int k), void *ctx)
{
    loop l = {.fn = fn, .ctx = ctx, .n = n, .next = 0};
    const int nt = tb_parallel_threads(threads, n);
    pthread_t th[TB_PARALLEL_MAX];
    loop_arg a[TB_PARALLEL_MAX];
    bool started[TB_PARALLEL_MAX] = {false};
    pthread_mutex_init(&l.lock, NULL);
    for (int w = 0; w < nt; w++) a[w] = (loop_arg){&l, w};
    for (int w = 1; w < nt; w++) started[w] = pthread_create(&th[w], NULL, loop_worker, &a[w]) == 0;
    loop_worker(&a[0]);
    for (int w = 1; w < nt; w++)
        if (started[w]) pthread_join(th[w], NULL);
    pthread_mutex_destroy(&l.lock);
}
