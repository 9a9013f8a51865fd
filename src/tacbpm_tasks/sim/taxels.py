"""Taxel grids: a pressure and shear map per fingertip pad, from the pad's individual contacts.

Each pad carries a flat grid of ``rows × cols`` taxels (:class:`~tacbpm_tasks.config.TaxelCfg`) in its frame.
Every control step, inside the captured graph and from the same contacts and solver forces as the pad
magnitudes of :mod:`tacbpm_tasks.sim.tactile` (the last physics substep's), three kernels run:

1. :func:`taxel_clear_kernel` zeroes the accumulator.
2. :func:`taxel_splat_kernel` (one thread per contact) takes each contact between a fingertip body and the
   object, splits its force on the pad into the part along the contact normal and the tangential rest, and
   spreads its normal force's component along the pad's net normal (the direction of the pad magnitude) and
   its tangential force over the taxels, with a Gaussian footprint around the contact point projected onto
   the grid (along the grid's normal). The footprint's std grows with penetration like a Hertz contact patch,
   std² = blur² + a²/4 with a = sqrt(skin_radius · depth). The weights are normalized over the grid, so each
   contact's normal force is conserved exactly, also when its footprint hangs over the grid's edge; a contact
   whose projected point lies beyond the edge (the back of the fingertip, the phalanx behind the pad) is felt
   at the nearest point of the edge: like the five magnitudes, the grid feels every contact on the fingertip.
3. :func:`taxel_finish_kernel` (one thread per pad) applies the pad model of
   :func:`~tacbpm_tasks.sim.tactile.tactile_update_kernel`: the pad's gain, relative noise per taxel, the pad's
   additive noise spread over its taxels (std ``force_noise / sqrt(rows · cols)`` each, so the grid's sum
   carries the pad's noise floor), and the dead-band: the whole grid is zero when the pad reports no contact
   (below its threshold) or drops out this step (the same draw as the pad's). The grid is not smoothed: it is
   the instantaneous map, so its shape never lags the contact.

Channels per taxel [N]: normal pressure (>= 0), then the tangential force on the pad along the grid's row axis
and column axis (the object dragging the skin: shear in the direction the object moves over the pad).

Conservation: the pad magnitude is the length of the vector sum of its contacts' normal forces, N = |Σ f_n,c|.
Each contact adds (f_n,c · N̂) to the pressure, so the grid's pressures sum to Σ f_n,c · N̂ = N exactly: to float32
rounding (measured ≤ 6e-7 relative; the tests allow 1e-4), for any number of contacts and however their normals
spread (a mesh fingertip pressed into a sphere makes dozens of contacts whose magnitudes add up to 1.5 N for every
1 N of net normal force). Only a contact pressing against the pad's net direction (> 90° from it: a mesh
fingertip's spray of contacts, or pinching a thin object round the fingertip) adds negative pressure, which the
reported grid clips at zero: then the reported sum exceeds N a little (≤ 1.7e-3 relative measured on
``robots/leap16_hand``'s mesh fingertips, 0 on the default hand's pad spheres). The reported grid also carries
the pad's gain and noise; the clean grid is ``Scene.taxel_clean``.

Why our own kernel and not MuJoCo Warp's tactile sensor (``mujoco_warp/_src/sensor.py``, ``_sensor_tactile``):
it reports per taxel the penetration depth [m] of the touching geoms' SDF at the taxel and the summed absolute
slip *velocity* along two axes — not forces, no signs, nothing that sums to the contact force. It needs a mesh
per pad for the taxel positions and SDF-capable counterparts, and runs in MuJoCo's sensor stage, which Newton's
``SolverMuJoCo`` builds from the Newton model without any MuJoCo sensors (there is nothing to switch on). Newton's
contacts and the solver's per-contact forces, which the pad magnitudes already use, give pressure and shear in
newtons for any pad shape of any hand.
"""

from __future__ import annotations

import warp as wp


@wp.func
def _surface_point(shape_body: wp.array[wp.int32], body_q: wp.array[wp.transform], shape: int, point: wp.vec3):
    """World position of a contact point given in its shape's body frame (the ground has no body)."""
    b = shape_body[shape]
    if b < 0:
        return point
    return wp.transform_point(body_q[b], point)


@wp.kernel(enable_backward=False)
def taxel_clear_kernel(
    # outputs
    taxel_raw: wp.array2d[wp.vec3],
):
    """Zero the accumulator (one thread per pad × taxel)."""
    i, k = wp.tid()
    taxel_raw[i, k] = wp.vec3(0.0, 0.0, 0.0)


@wp.func
def _pad_of_contact(
    shape_pad_row: wp.array[wp.int32],
    shape_body: wp.array[wp.int32],
    s0: int,
    s1: int,
    pads_per_world: int,
    bodies_per_world: int,
    object_body: int,
):
    """(pad row, sign of the force on the pad) of a contact between a pad's shape and its world's object, else -1."""
    r0 = shape_pad_row[s0]
    r1 = shape_pad_row[s1]
    if r0 >= 0 and shape_body[s1] == (r0 // pads_per_world) * bodies_per_world + object_body:
        return r0, 1.0
    if r1 >= 0 and shape_body[s0] == (r1 // pads_per_world) * bodies_per_world + object_body:
        return r1, -1.0
    return -1, 1.0


@wp.func
def _spread(
    load: wp.vec3,
    row: int,
    cx: float,
    cy: float,
    hx: float,
    hy: float,
    rows: int,
    cols: int,
    pitch: float,
    inv_two_var: float,
    taxel_raw: wp.array2d[wp.vec3],
):
    """Add ``load`` to pad ``row``'s taxels under a Gaussian footprint at (cx, cy), its weights summing to one."""
    # weights relative to the nearest taxel's (>= 1 in all), so their sum never underflows
    d2_min = float(1.0e30)
    for k in range(rows * cols):
        dx = float(k // cols) * pitch - hx - cx
        dy = float(k % cols) * pitch - hy - cy
        d2_min = wp.min(d2_min, dx * dx + dy * dy)
    total = float(0.0)
    for k in range(rows * cols):
        dx = float(k // cols) * pitch - hx - cx
        dy = float(k % cols) * pitch - hy - cy
        total += wp.exp(-(dx * dx + dy * dy - d2_min) * inv_two_var)
    for k in range(rows * cols):
        dx = float(k // cols) * pitch - hx - cx
        dy = float(k % cols) * pitch - hy - cy
        w = wp.exp(-(dx * dx + dy * dy - d2_min) * inv_two_var)
        wp.atomic_add(taxel_raw, row, k, w * load / total)


@wp.kernel(enable_backward=False)
def taxel_splat_kernel(
    num_contacts: wp.array[wp.int32],
    contact_shape0: wp.array[wp.int32],
    contact_shape1: wp.array[wp.int32],
    contact_point0: wp.array[wp.vec3],
    contact_point1: wp.array[wp.vec3],
    contact_offset0: wp.array[wp.vec3],
    contact_offset1: wp.array[wp.vec3],
    contact_normal: wp.array[wp.vec3],
    contact_force: wp.array[wp.spatial_vector],
    force_matrix: wp.array2d[wp.vec3],
    friction_matrix: wp.array2d[wp.vec3],
    shape_body: wp.array[wp.int32],
    body_q: wp.array[wp.transform],
    shape_pad_row: wp.array[wp.int32],
    pad_body: wp.array[wp.int32],
    grid_frame: wp.array[wp.transform],
    pads_per_world: int,
    bodies_per_world: int,
    object_body: int,
    rows: int,
    cols: int,
    pitch: float,
    blur: float,
    skin_radius: float,
    # outputs
    taxel_raw: wp.array2d[wp.vec3],
):
    """Spread every pad-object contact's force over its pad's taxels (one thread per contact slot).

    Inputs: Newton's contacts (count; shapes, points and surface offsets in their bodies' frames; world normal from
    shape 0 to shape 1; the solver's force on shape 0, linear part first [N]); the contact sensor's net force on each
    pad row (world * pads + pad) from the object and its tangential part [N] (their difference is the pad's net
    normal force); each shape's body (-1: static) and pad row (-1: not on a fingertip); the body poses; per pad row
    its body and the grid's frame in it (z: outward normal, x: row axis); the world layout (pads and bodies per
    world, the object's template-local body); the grid (rows along x, cols along y, pitch [m]) and the footprint
    (``blur``: std [m] of a point contact; ``skin_radius``: curvature radius [m] of the Hertz widening, 0: none).
    Output: ``taxel_raw`` accumulates (normal, shear x, shear y) [N] per pad row and taxel (row-major).
    """
    tid = wp.tid()
    if tid >= num_contacts[0]:
        return
    s0 = contact_shape0[tid]
    s1 = contact_shape1[tid]
    if s0 < 0 or s1 < 0:
        return
    row, sign = _pad_of_contact(shape_pad_row, shape_body, s0, s1, pads_per_world, bodies_per_world, object_body)
    if row < 0:
        return
    net_normal = force_matrix[row, 0] - friction_matrix[row, 0]
    if wp.length(net_normal) <= 0.0:
        return  # the pad reads no normal force (and reports no contact)
    f = sign * wp.spatial_top(contact_force[tid])  # the force on the pad's body
    n = wp.normalize(contact_normal[tid])
    fn = wp.dot(f, n)
    ft = f - fn * n
    pressure = fn * wp.dot(n, wp.normalize(net_normal))  # the part along the pad's net normal: sums to its length
    p0 = _surface_point(shape_body, body_q, s0, contact_point0[tid] + contact_offset0[tid])
    p1 = _surface_point(shape_body, body_q, s1, contact_point1[tid] + contact_offset1[tid])
    depth = wp.max(-wp.dot(p1 - p0, n), 0.0)
    X = body_q[pad_body[row]] * grid_frame[row]
    p_local = wp.transform_point(wp.transform_inverse(X), 0.5 * (p0 + p1))
    ft_local = wp.quat_rotate_inv(wp.transform_get_rotation(X), ft)
    # the footprint's centre on the grid, within its extent (a contact beyond the edge is felt at the edge)
    hx = 0.5 * float(rows - 1) * pitch
    hy = 0.5 * float(cols - 1) * pitch
    cx = wp.clamp(p_local[0], -hx, hx)
    cy = wp.clamp(p_local[1], -hy, hy)
    inv_two_var = 1.0 / (2.0 * (blur * blur + 0.25 * skin_radius * depth))
    load = wp.vec3(pressure, ft_local[0], ft_local[1])
    _spread(load, row, cx, cy, hx, hy, rows, cols, pitch, inv_two_var, taxel_raw)


@wp.kernel(enable_backward=False)
def taxel_finish_kernel(
    taxel_raw: wp.array2d[wp.vec3],
    force_out: wp.array[float],
    gain: wp.array[float],
    step: wp.array[wp.int32],
    force_noise: float,
    force_noise_rel: float,
    dropout: float,
    seed: int,
    # outputs
    taxel_out: wp.array2d[wp.vec3],
):
    """The pad model on each grid: gain, noise, dead-band and dropout (one thread per pad row).

    Runs after :func:`~tacbpm_tasks.sim.tactile.tactile_update_kernel` and before the step counter advances:
    it reads the pad's reported force and repeats the pad's dropout draw.

    Args:
        taxel_raw: Clean (normal, shear x, shear y) [N] per pad row and taxel.
        force_out: The pad's reported force [N] this step (zero: no contact reported).
        gain: Per-pad sensitivity.
        step: Step counter (one element), the pad kernel's noise stream position.
        force_noise: The pad's additive force noise std [N] (spread over the taxels).
        force_noise_rel: Multiplicative noise std per taxel reading.
        dropout: Probability that a pad reads zero this step (the pad's draw).
        seed: Noise seed (the pad kernel's).
        taxel_out: Reported (pressure >= 0, shear x, shear y) [N] per pad row and taxel.
    """
    i = wp.tid()
    n_taxel = taxel_raw.shape[1]
    # the pad kernel's draws, in its order: two for the force noise, then the dropout
    rng = wp.rand_init(seed, step[0] * force_out.shape[0] + i)
    if force_noise > 0.0 or force_noise_rel > 0.0:
        wp.randn(rng)
        wp.randn(rng)
    dropped = False
    if dropout > 0.0:
        if wp.randf(rng) < dropout:
            dropped = True
    if dropped or not (force_out[i] > 0.0):
        for k in range(n_taxel):
            taxel_out[i, k] = wp.vec3(0.0, 0.0, 0.0)
        return
    g = gain[i]
    noisy = force_noise > 0.0 or force_noise_rel > 0.0
    add_std = force_noise / wp.sqrt(float(n_taxel))
    trng = wp.rand_init(seed + 7919, step[0] * force_out.shape[0] + i)  # the taxels' own stream
    for k in range(n_taxel):
        v = g * taxel_raw[i, k]
        if noisy:
            for c in range(3):
                v[c] = v[c] + v[c] * force_noise_rel * wp.randn(trng) + add_std * wp.randn(trng)
        v[0] = wp.max(v[0], 0.0)
        if not (wp.isfinite(v[0]) and wp.isfinite(v[1]) and wp.isfinite(v[2])):
            v = wp.vec3(0.0, 0.0, 0.0)
        taxel_out[i, k] = v
