// One mask's growth over the window (kernels/geodesic.cl), included by both
// of its kernels.  In scope: float cost[CELLS] and int where[CELLS] (both
// initialised), ulong *pool (POOL_CAP + 1 entries, 32-byte aligned), float acc[CHANNELS];
// macros ADD_COLOUR(gi) (acc += colour of cell gi), REACH(k, gi, hi, old)
// (|I(h) - I(0)| + gamma |I(h) - I(g)| for the neighbour hi of gi in
// direction k: up, left, right, down), TOUCH(hi, fresh) (note a cell seen for
// the first time) and BEFORE_PUSHES(gi) (run before gi's neighbours are
// pushed).  Declares `taken`, the mask's size, and leaves every cell it
// popped DONE.
//
// Operators and builtins.h's IMIN / IMAX instead of OpenCL's min, max and
// vload4: PoCL compiles those as calls, which cost more than the scan itself.
    cost[SEED_CELL] = 0.0f;
    pool[0] = (ulong)(uint)SEED_CELL;  // cost 0
    where[SEED_CELL] = 0;
    int size = 1;
    for (int ch = 0; ch < CHANNELS; ++ch) acc[ch] = 0.0f;
    int taken = 0;
    ulong next_item = 0;    // the pool's minimum, when have_next
    bool have_next = false;
    while (size > 0) {
        ulong top_item;
        if (have_next) {
            top_item = next_item;
            have_next = false;
        } else {
            // One scan finds the two smallest entries.  The next pop takes the
            // second one, or a push below it, without a scan of its own.
            ulong4 low = (ulong4)(ULONG_MAX), second = (ulong4)(ULONG_MAX);
            int i = 0;
            for (; i + 4 <= size; i += 4) {
                const ulong4 v = ((const ulong4 *)pool)[i >> 2];
                const ulong4 high = low > v ? low : v;
                second = second < high ? second : high;
                low = low < v ? low : v;
            }
            ulong low1 = ULONG_MAX, second1 = ULONG_MAX;
            for (; i < size; ++i) {
                const ulong v = pool[i];
                second1 = IMIN(second1, IMAX(low1, v));
                low1 = IMIN(low1, v);
            }
            const ulong lo_xy = IMIN(low.x, low.y), hi_xy = IMAX(low.x, low.y);
            const ulong lo_zw = IMIN(low.z, low.w), hi_zw = IMAX(low.z, low.w);
            const ulong low4 = IMIN(lo_xy, lo_zw);
            const ulong second4 = IMIN(IMIN(IMAX(lo_xy, lo_zw), IMIN(hi_xy, hi_zw)),
                                       IMIN(IMIN(second.x, second.y), IMIN(second.z, second.w)));
            top_item = IMIN(low4, low1);
            next_item = IMIN(IMAX(low4, low1), IMIN(second4, second1));
            have_next = true;
        }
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
            const int slot = where[hi];
            // DONE (-1) is below every reach, UNSEEN (+inf) above.  Integer
            // masks keep this branch-free (as bools the compiler branches).
            const int push = -(int)(reach < old);   // 0 or -1
            const int fresh = -(int)(old == UNSEEN);
            const int cand = slot ^ ((slot ^ size) & fresh);
            const int at = POOL_CAP ^ ((POOL_CAP ^ cand) & push);
            const ulong item = ((ulong)as_uint(reach) << 32) | (ulong)(uint)hi;
            pool[at] = item;  // a rejected push writes the dummy slot
            // A lowered cost comes as a push too, so next_item stays the minimum.
            next_item = (push && item < next_item) ? item : next_item;
            where[hi] = slot ^ ((slot ^ at) & push);
            cost[hi] = reach < old ? reach : old;
            size -= push & fresh;
            TOUCH(hi, (push & fresh) != 0);
        }
    }
