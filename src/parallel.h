// A parallel loop over independent jobs (private to the library): the jobs'
// indices handed out in order, under a lock, to a few threads, the calling
// thread one of them. Used by discover's simulations, its term screening
// and identify fit's trajectories.
#ifndef TB_PARALLEL_H
#define TB_PARALLEL_H

#define TB_PARALLEL_MAX 16

// The threads tb_parallel_for runs n jobs on when asked for `threads`: at
// least 1, at most TB_PARALLEL_MAX and at most n.
int tb_parallel_threads(int threads, int n);

// Runs fn(ctx, w, k) for every k in 0..n-1 on tb_parallel_threads(threads,
// n) threads; w is the thread's index (0: the caller's), for scratch of its
// own. A thread that cannot be started leaves its share to the others.
void tb_parallel_for(int n, int threads, void (*fn)(void *ctx, int w, int k), void *ctx);

#endif
