// One relaxation step of the pixel-migration mass-spring lattice, in two
// kernels: spring_forces evaluates every spring once (Eq. 4.5 plus the
// angular force, Eq. 4.6-4.7), then relax_step has every node gather its (at
// most 4) spring forces, apply damping (Eq. 4.8) and take a forward
// (semi-implicit) Euler step.  Positions ping-pong between buffers; no
// atomics: each node's sum is formed in a fixed order, so results are
// deterministic.
// Positions are in output pixels; node (i, j) rests at
// ((j + 0.5) U - 0.5, (i + 0.5) U - 0.5).
#pragma OPENCL FP_CONTRACT OFF
#include "builtins.h"

typedef struct {
    float spacing;        // U, rest distance between neighbours
    float angular;        // alpha, weight of the angular force
    float time_step;
    float max_step;       // largest move of a node per step (px)
    float tether_radius;  // beyond this distance from home a tether pulls back
    float tether;         // tether stiffness
    float max_offset;     // hard limit of the distance from home (px)
    int pinned;           // rings of border nodes held at home
    int mass_from_springs; // node mass = sum of incident stiffness (else 1)
    int anchored;         // add the sub-pixel edge anchors (subpixel.cl)
    int pulled;           // add the per-node pull towards home (freedom.cl)
    int pad2;
} relax_settings;

// atan(x) for |x| <= 1 within 0.0016 rad (a polynomial: cheaper than atan2
// on CPUs, and identical on every device).
inline float atan_unit(const float x)
{
    const float ax = FABS(x);
    return 0.78539816f * x - x * (ax - 1.0f) * (0.2447f + 0.0663f * ax);
}

// Force on end `a` of the spring a->b from its stretch and from the angular
// spring; the force on `b` is exactly its negative.
// spring = (rest length, stiffness, tangent.x, tangent.y).
inline float2 spring_force_on_a(const float2 a, const float2 b, const float4 spring,
                                const float angular)
{
    const float2 tangent = spring.zw;
    const float2 e = b - a;
    const float len = SQRT(e.x * e.x + e.y * e.y);
    if (len <= 1e-12f) return (float2)(0.0f, 0.0f);
    const float2 dir = e / len;
    float2 force = (spring.y * (len - spring.x)) * dir;
    // Angle of the (directionless) spring from the edge tangent, in
    // [-pi/2, pi/2].  Only springs closer to the tangent than to the gradient
    // are turned: a spring that crosses the edge is meant to collapse, not to
    // turn.
    float c = tangent.x * e.x + tangent.y * e.y;
    float s = tangent.x * e.y - tangent.y * e.x;
    const bool folded = c < 0.0f;
    if (folded) { c = -c; s = -s; }
#ifdef ANGULAR_ALONG_GRADIENT
    // Eq. 4.6 as written: every spring, the force along the gradient's unit
    // vector G^ (the tangent's normal), signed to turn the spring as below:
    // G^ . n = t . e / |e|, so G^ flips with the fold (the same test, not a
    // second, differently rounded one).
    if (angular != 0.0f && (c != 0.0f || s != 0.0f)) {
        const float delta = atan2(s, c);
        const float2 along_gradient = folded ? (float2)(tangent.y, -tangent.x)
                                             : (float2)(-tangent.y, tangent.x);
        force += (angular * delta) * along_gradient;
    }
#else
    if (angular != 0.0f && c > FABS(s)) {
        const float delta = atan_unit(s / c);
        const float2 normal = (float2)(-dir.y, dir.x);
        // Turn the spring by -delta: b moves along -normal, a along +normal.
        force += (angular * delta) * normal;
    }
#endif
    return force;
}

// What the relaxation reads of a spring, in one load: (rest, stiffness,
// tangent).
__kernel void pack_springs(__global const float4 *params_h,
                           __global const float4 *params_v,
                           __global const float2 *tangent_h,
                           __global const float2 *tangent_v,
                           __global float4 *packed_h,
                           __global float4 *packed_v,
                           const int rows, const int cols)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    if (col + 1 < cols) {
        const int s = row * (cols - 1) + col;
        packed_h[s] = (float4)(params_h[s].xy, tangent_h[s]);
    }
    if (row + 1 < rows) {
        const int s = row * cols + col;
        packed_v[s] = (float4)(params_v[s].xy, tangent_v[s]);
    }
}

// spring_force_on_a (without ANGULAR_ALONG_GRADIENT) in scalars and without
// branches: every case's value is computed and the branch's one selected, so
// the results are the same, lane by lane, and PoCL vectorises the kernel
// across work-items (2.9x faster at 512^2 on a 2-core CPU).
inline void spring_force_xy(const float ax, const float ay, const float bx, const float by,
                            const float rest, const float stiffness, const float tx,
                            const float ty, const float angular, float *fx, float *fy)
{
    const float ex = bx - ax, ey = by - ay;
    const float len = SQRT(ex * ex + ey * ey);
    const float dx = ex / len, dy = ey / len;
    const float pull = stiffness * (len - rest);
    float x = pull * dx, y = pull * dy;
    float c = tx * ex + ty * ey;
    float s = tx * ey - ty * ex;
    const bool folded = c < 0.0f;
    c = folded ? -c : c;
    s = folded ? -s : s;
    const float turn = angular * atan_unit(s / c);
    const bool turned = angular != 0.0f && c > FABS(s);
    x = turned ? x + turn * -dy : x;
    y = turned ? y + turn * dx : y;
    const bool slack = len <= 1e-12f;
    *fx = slack ? 0.0f : x;
    *fy = slack ? 0.0f : y;
}

// Where y lies in a float2 (1): the kernel argument on PoCL (see spring_forces);
// a constant elsewhere, so that a GPU compiler may merge the x and y loads.
// -DPIXMIG_CONST_LANE takes the constant on PoCL too (tests compare the two).
#if defined(PIXMIG_POCL) && !defined(PIXMIG_CONST_LANE)
#define LANE_OF(argument) (argument)
#else
#define LANE_OF(argument) 1
#endif

// Per node, the force its right and its down spring exert on it (end `a`);
// the other end receives the negative.  Evaluating each spring once halves
// the work of the gather below.
// The float2 and float4 buffers are read as floats; `y_lane` is 1, the lane of
// y in a float2, passed at run time: with a constant 1 the compiler pairs the
// x and y work into 2-lane vectors, and PoCL then cannot vectorise across
// work-items.  The last column's and row's missing springs load in-bounds
// neighbours and drop the result.
__kernel void spring_forces(__global const float *position,
                            __global const float *packed_h,
                            __global const float *packed_v,
                            __global float *force_h,
                            __global float *force_v,
                            const int rows, const int cols, const float angular,
                            const int y_lane)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int node = row * cols + col;
    const bool right = col + 1 < cols, down = row + 1 < rows;
    const int sh = right ? row * (cols - 1) + col : 0, sv = down ? node : 0;
    const int nr = right ? node + 1 : node, nd = down ? node + cols : node;
    const int k = LANE_OF(y_lane);
#ifdef ANGULAR_ALONG_GRADIENT
    const float2 p = (float2)(position[2 * node], position[2 * node + k]);
    if (right) {
        const float2 f = spring_force_on_a(p, (float2)(position[2 * nr], position[2 * nr + k]),
                                           (float4)(packed_h[4 * sh], packed_h[4 * sh + k],
                                                    packed_h[4 * sh + 2 * k], packed_h[4 * sh + 3 * k]), angular);
        force_h[2 * sh] = f.x; force_h[2 * sh + k] = f.y;
    }
    if (down) {
        const float2 f = spring_force_on_a(p, (float2)(position[2 * nd], position[2 * nd + k]),
                                           (float4)(packed_v[4 * sv], packed_v[4 * sv + k],
                                                    packed_v[4 * sv + 2 * k], packed_v[4 * sv + 3 * k]), angular);
        force_v[2 * sv] = f.x; force_v[2 * sv + k] = f.y;
    }
#else
    const float px = position[2 * node], py = position[2 * node + k];
    float hx, hy, vx, vy;
    spring_force_xy(px, py, position[2 * nr], position[2 * nr + k], packed_h[4 * sh],
                    packed_h[4 * sh + k], packed_h[4 * sh + 2 * k], packed_h[4 * sh + 3 * k],
                    angular, &hx, &hy);
    spring_force_xy(px, py, position[2 * nd], position[2 * nd + k], packed_v[4 * sv],
                    packed_v[4 * sv + k], packed_v[4 * sv + 2 * k], packed_v[4 * sv + 3 * k],
                    angular, &vx, &vy);
    if (right) { force_h[2 * sh] = hx; force_h[2 * sh + k] = hy; }
    if (down) { force_v[2 * sv] = vx; force_v[2 * sv + k] = vy; }
#endif
}

// Per node, constants of the whole relaxation: (damping, mass).  A node is
// damped by the largest damping of its springs; its mass is 1, or the sum of
// its springs' stiffness when mass_from_springs is set.
__kernel void node_constants(__global const float4 *params_h,
                             __global const float4 *params_v,
                             __global float2 *constants,
                             const int rows, const int cols, const int mass_from_springs)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    float damping = 0.0f, stiffness_sum = 0.0f;
    float4 sp;
    if (col > 0) {
        sp = params_h[row * (cols - 1) + col - 1];
        damping = FMAX(damping, sp.z); stiffness_sum += sp.y;
    }
    if (col + 1 < cols) {
        sp = params_h[row * (cols - 1) + col];
        damping = FMAX(damping, sp.z); stiffness_sum += sp.y;
    }
    if (row > 0) {
        sp = params_v[(row - 1) * cols + col];
        damping = FMAX(damping, sp.z); stiffness_sum += sp.y;
    }
    if (row + 1 < rows) {
        sp = params_v[row * cols + col];
        damping = FMAX(damping, sp.z); stiffness_sum += sp.y;
    }
    constants[row * cols + col] = (float2)(
        damping, mass_from_springs ? FMAX(stiffness_sum, 1e-3f) : 1.0f);
}

// Gather the (at most 4) spring forces of each node, add the anchor, the home pull and
// the tether, damp
// (Eq. 4.8) and take the Euler step under the constraints.
// Like spring_forces: float2 and float8 buffers read as floats with y at
// y_lane (1), and every branch a selection of values computed for every node
// (pinned nodes included), so that PoCL vectorises it across work-items.
__kernel void relax_step(__global const float *position_in,
                         __global const float *velocity_in,
                         __global float *position_out,
                         __global float *velocity_out,
                         __global const float *constants,
                         __global const float *force_h,
                         __global const float *force_v,
                         __global const float *anchor,
                         __global const float *home_pull,
                         const int rows, const int cols,
                         const relax_settings cfg, const int y_lane_argument)
{
    const int y_lane = LANE_OF(y_lane_argument);
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int node = row * cols + col;
    const float hx = (col + 0.5f) * cfg.spacing - 0.5f, hy = (row + 0.5f) * cfg.spacing - 0.5f;
    const float px = position_in[2 * node], py = position_in[2 * node + y_lane];
    const float vx = velocity_in[2 * node], vy = velocity_in[2 * node + y_lane];

    const int pin = cfg.pinned;
    const bool pinned = row < pin || col < pin || row >= rows - pin || col >= cols - pin;

    // Fixed order: left, right, up, down.
    const bool left = col > 0, right = col + 1 < cols, up = row > 0, down = row + 1 < rows;
    const int sl = left ? row * (cols - 1) + col - 1 : 0, sr = right ? row * (cols - 1) + col : 0;
    const int su = up ? (row - 1) * cols + col : 0, sd = down ? row * cols + col : 0;
    float fx = 0.0f, fy = 0.0f;
    fx = left ? fx - force_h[2 * sl] : fx;        fy = left ? fy - force_h[2 * sl + y_lane] : fy;
    fx = right ? fx + force_h[2 * sr] : fx;       fy = right ? fy + force_h[2 * sr + y_lane] : fy;
    fx = up ? fx - force_v[2 * su] : fx;          fy = up ? fy - force_v[2 * su + y_lane] : fy;
    fx = down ? fx + force_v[2 * sd] : fx;        fy = down ? fy + force_v[2 * sd + y_lane] : fy;
    // Sub-pixel edge anchor (subpixel.cl): pulls the node onto its edge line.
    {
        const int a = cfg.anchored ? 8 * node : 0;
        const float a0 = anchor[a], a1 = anchor[a + y_lane], a2 = anchor[a + 2 * y_lane],
                    a3 = anchor[a + 3 * y_lane], a4 = anchor[a + 4 * y_lane];
        const float ax = a3 - (a0 * px + a1 * py), ay = a4 - (a1 * px + a2 * py);
        fx = cfg.anchored ? fx + ax : fx;
        fy = cfg.anchored ? fy + ay : fy;
    }
    // Pull towards home, weaker near strong coherent edges (freedom.cl).
    {
        const float k = home_pull[cfg.pulled ? node : 0];
        fx = cfg.pulled ? fx - k * (px - hx) : fx;
        fy = cfg.pulled ? fy - k * (py - hy) : fy;
    }
    const float damping = constants[2 * node], mass = constants[2 * node + y_lane];

    float ox = px - hx, oy = py - hy;
    float dist = SQRT(ox * ox + oy * oy);
    {
        const float t = cfg.tether * (dist - cfg.tether_radius) / dist;
        const bool tethered = dist > cfg.tether_radius;
        fx = tethered ? fx - t * ox : fx;
        fy = tethered ? fy - t * oy : fy;
    }

    const float rate = cfg.time_step / mass;
    const float nvx = vx + rate * (fx - damping * vx), nvy = vy + rate * (fy - damping * vy);
    float sx = cfg.time_step * nvx, sy = cfg.time_step * nvy;
    const float step_len = SQRT(sx * sx + sy * sy);
    {
        const float shrink = cfg.max_step / step_len;
        const bool limited = step_len > cfg.max_step;
        sx = limited ? sx * shrink : sx;
        sy = limited ? sy * shrink : sy;
    }
    float qx = px + sx, qy = py + sy;

    // Border nodes slide along the frame; nobody leaves the frame or strays
    // further than max_offset from home (this bounds the interpolation search).
    const float lo_x = 0.5f * cfg.spacing - 0.5f, lo_y = 0.5f * cfg.spacing - 0.5f;
    const float hi_x = (cols - 0.5f) * cfg.spacing - 0.5f, hi_y = (rows - 0.5f) * cfg.spacing - 0.5f;
    ox = qx - hx; oy = qy - hy;
    dist = SQRT(ox * ox + oy * oy);
    {
        const float pull = cfg.max_offset / dist;
        const bool far = dist > cfg.max_offset;
        qx = far ? hx + pull * ox : qx;
        qy = far ? hy + pull * oy : qy;
    }
    qx = FMIN(FMAX(qx, lo_x), hi_x);
    qy = FMIN(FMAX(qy, lo_y), hi_y);
    qx = (col == 0 || col == cols - 1) ? hx : qx;
    qy = (row == 0 || row == rows - 1) ? hy : qy;
    position_out[2 * node] = pinned ? hx : qx;
    position_out[2 * node + y_lane] = pinned ? hy : qy;
    // The velocity is the move actually made, after every constraint.
    velocity_out[2 * node] = pinned ? 0.0f : (qx - px) / cfg.time_step;
    velocity_out[2 * node + y_lane] = pinned ? 0.0f : (qy - py) / cfg.time_step;
}

// One separable pass of the [1 2 1] / 4 binomial filter over the nodes'
// displacements from home, along rows (along_rows = 1) or columns, with the
// edge node repeated (scipy's mode 'nearest').  A lattice of four-neighbour
// springs has no shear stiffness, so a region hemmed in by its neighbours
// buckles at the node scale; the filter removes that mode (period 2 exactly)
// and leaves linear fields, so uniformly swelling or shrinking regions, as
// they are.  Frame nodes keep their normal coordinate at home, as in
// relax_step; convex weights keep every other constraint.
inline float2 home_of(const int col, const int row, const float spacing)
{
    return (float2)((col + 0.5f) * spacing - 0.5f, (row + 0.5f) * spacing - 0.5f);
}

__kernel void smooth_displacement(__global const float2 *position_in,
                                  __global float2 *position_out,
                                  const int rows, const int cols, const float spacing,
                                  const int along_rows)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int col_b = along_rows ? IMAX(col - 1, 0) : col;
    const int col_a = along_rows ? IMIN(col + 1, cols - 1) : col;
    const int row_b = along_rows ? row : IMAX(row - 1, 0);
    const int row_a = along_rows ? row : IMIN(row + 1, rows - 1);
    const float2 home = home_of(col, row, spacing);
    const float2 moved =
        0.25f * (position_in[row_b * cols + col_b] - home_of(col_b, row_b, spacing))
        + 0.5f * (position_in[row * cols + col] - home)
        + 0.25f * (position_in[row_a * cols + col_a] - home_of(col_a, row_a, spacing));
    float2 q = home + moved;
    if (col == 0 || col == cols - 1) q.x = home.x;
    if (row == 0 || row == rows - 1) q.y = home.y;
    position_out[row * cols + col] = q;
}
