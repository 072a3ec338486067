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

// Per node, the force its right and its down spring exert on it (end `a`);
// the other end receives the negative.  Evaluating each spring once halves
// the work of the gather below.
__kernel void spring_forces(__global const float2 *position,
                            __global const float4 *packed_h,
                            __global const float4 *packed_v,
                            __global float2 *force_h,
                            __global float2 *force_v,
                            const int rows, const int cols, const float angular)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int node = row * cols + col;
    const float2 p = position[node];
    if (col + 1 < cols) {
        const int s = row * (cols - 1) + col;
        force_h[s] = spring_force_on_a(p, position[node + 1], packed_h[s], angular);
    }
    if (row + 1 < rows) {
        const int s = row * cols + col;
        force_v[s] = spring_force_on_a(p, position[node + cols], packed_v[s], angular);
    }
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
__kernel void relax_step(__global const float2 *position_in,
                         __global const float2 *velocity_in,
                         __global float2 *position_out,
                         __global float2 *velocity_out,
                         __global const float2 *constants,
                         __global const float2 *force_h,
                         __global const float2 *force_v,
                         __global const float8 *anchor,
                         __global const float *home_pull,
                         const int rows, const int cols,
                         const relax_settings cfg)
{
    const int col = get_global_id(0);
    const int row = get_global_id(1);
    if (row >= rows || col >= cols) return;
    const int node = row * cols + col;
    const float2 home = (float2)((col + 0.5f) * cfg.spacing - 0.5f,
                                 (row + 0.5f) * cfg.spacing - 0.5f);
    const float2 p = position_in[node];
    const float2 v = velocity_in[node];

    const int pin = cfg.pinned;
    if (row < pin || col < pin || row >= rows - pin || col >= cols - pin) {
        position_out[node] = home;
        velocity_out[node] = (float2)(0.0f, 0.0f);
        return;
    }

    // Fixed order: left, right, up, down.
    float2 force = (float2)(0.0f, 0.0f);
    if (col > 0) force -= force_h[row * (cols - 1) + col - 1];
    if (col + 1 < cols) force += force_h[row * (cols - 1) + col];
    if (row > 0) force -= force_v[(row - 1) * cols + col];
    if (row + 1 < rows) force += force_v[row * cols + col];
    // Sub-pixel edge anchor (subpixel.cl): pulls the node onto its edge line.
    if (cfg.anchored) {
        const float8 an = anchor[node];
        force += (float2)(an.s3 - (an.s0 * p.x + an.s1 * p.y),
                          an.s4 - (an.s1 * p.x + an.s2 * p.y));
    }
    // Pull towards home, weaker near strong coherent edges (freedom.cl).
    if (cfg.pulled) force -= home_pull[node] * (p - home);
    const float2 node_constant = constants[node];
    const float damping = node_constant.x, mass = node_constant.y;

    float2 offset = p - home;
    float dist = SQRT(offset.x * offset.x + offset.y * offset.y);
    if (dist > cfg.tether_radius)
        force -= (cfg.tether * (dist - cfg.tether_radius) / dist) * offset;

    const float2 v_new = v + (cfg.time_step / mass) * (force - damping * v);
    float2 step = cfg.time_step * v_new;
    const float step_len = SQRT(step.x * step.x + step.y * step.y);
    if (step_len > cfg.max_step) step *= cfg.max_step / step_len;
    float2 q = p + step;

    // Border nodes slide along the frame; nobody leaves the frame or strays
    // further than max_offset from home (this bounds the interpolation search).
    const float2 lo = (float2)(0.5f * cfg.spacing - 0.5f, 0.5f * cfg.spacing - 0.5f);
    const float2 hi = (float2)((cols - 0.5f) * cfg.spacing - 0.5f,
                               (rows - 0.5f) * cfg.spacing - 0.5f);
    offset = q - home;
    dist = SQRT(offset.x * offset.x + offset.y * offset.y);
    if (dist > cfg.max_offset) q = home + (cfg.max_offset / dist) * offset;
    q = (float2)(FMIN(FMAX(q.x, lo.x), hi.x), FMIN(FMAX(q.y, lo.y), hi.y));
    if (col == 0 || col == cols - 1) q.x = home.x;
    if (row == 0 || row == rows - 1) q.y = home.y;
    position_out[node] = q;
    // The velocity is the move actually made, after every constraint.
    velocity_out[node] = (q - p) / cfg.time_step;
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
