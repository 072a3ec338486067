// One mask's growth over the window (kernels/geodesic.cl), included by both
// of its kernels.  In scope: float cost[CELLS] (initialised), int where[CELLS],
// ulong pool[POOL_CAP + 1], float acc[CHANNELS]; macros ADD_COLOUR(gi) (acc +=
// colour of cell gi), REACH(k, gi, hi, old) (|I(h) - I(0)| + gamma |I(h) -
// I(g)| for the neighbour hi of gi in direction k: up, left, right, down),
// TOUCH(hi, fresh) (note a cell seen for the first time) and BEFORE_PUSHES(gi)
// (run before gi's neighbours are pushed).  Declares `taken`,
// the mask's size, and leaves every cell it popped DONE.
    cost[SEED_CELL] = 0.0f;
    pool[0] = (ulong)(uint)SEED_CELL;  // cost 0
    where[SEED_CELL] = 0;
    int size = 1;
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int taken = 0;
    while (size > 0) {
        ulong top_item = pool[0];
        for (int i = 1; i < size; ++i) top_item = pool[i] < top_item ? pool[i] : top_item;
        const int gi = (int)(uint)top_item;
        const float gcost = as_float((uint)(top_item >> 32));
        // Remove it: the last entry fills its place.
        const ulong last = pool[--size];
        const int hole = where[gi];
        pool[hole] = last;
        where[(int)(uint)last] = hole;
        cost[gi] = DONE;
        ADD_COLOUR(gi);
        if (++taken == MASK) break;
        BEFORE_PUSHES(gi);
        for (int k = 0; k < 4; ++k) {
            const int dcell = k == 0 ? -W : (k == 1 ? -1 : (k == 2 ? 1 : W));
            const int hi = gi + dcell;
            const float old = cost[hi];
            const float reach = gcost + REACH(k, gi, hi, old);
            // DONE (-1) is below every reach, UNSEEN (+inf) above.
            const bool push = reach < old;
            const bool fresh = old == UNSEEN;
            const int at = push ? (fresh ? size : where[hi]) : POOL_CAP;
            pool[at] = ((ulong)as_uint(reach) << 32) | (ulong)(uint)hi;
            where[hi] = push ? at : where[hi];
            cost[hi] = push ? reach : old;
            size += (push && fresh) ? 1 : 0;
            TOUCH(hi, push && fresh);
        }
    }
