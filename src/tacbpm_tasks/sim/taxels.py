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

4. :func:`taxel_sensor_kernel` (one thread per pad row, only with one of ``TaxelCfg``'s sensor faults on): what a
   real array does to that map, in the order it happens: crosstalk (each taxel leaks ``crosstalk`` of its reading
   to each of its four neighbours; an edge taxel keeps the share that would leave the grid, so the pad's sum is
   conserved exactly), hysteresis (a first-order lag per channel with the time constant ``rise_steps`` while the
   reading's magnitude grows and ``fall_steps`` while it falls, its state kept per world and cleared at the
   world's reset), saturation (pressure in [0, ``saturation``], shear within ±``saturation``), quantization
   (multiples of ``resolution``), dead taxels (a mask drawn per world, pad and taxel at each reset, a share
   ``dead_fraction`` of them reading zero), and the pad's dead-band again (the grid is zero while the pad reports
   no contact; the lag's state goes on falling meanwhile).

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


@wp.struct
class TaxelContacts:
    """What the splat reads of one physics step's contacts: Newton's, the solver's forces and the sensor's sums."""

    count: wp.array[wp.int32]
    """Number of contacts (one element)."""
    shape0: wp.array[wp.int32]
    """First shape of each contact slot."""
    shape1: wp.array[wp.int32]
    """Second shape of each contact slot."""
    point0: wp.array[wp.vec3]
    """Contact point on shape 0 [m], its body's frame."""
    point1: wp.array[wp.vec3]
    """Contact point on shape 1 [m], its body's frame."""
    offset0: wp.array[wp.vec3]
    """Surface offset of ``point0`` [m], its body's frame."""
    offset1: wp.array[wp.vec3]
    """Surface offset of ``point1`` [m], its body's frame."""
    normal: wp.array[wp.vec3]
    """Contact normal from shape 0 to shape 1, world frame."""
    force: wp.array[wp.spatial_vector]
    """The solver's force on shape 0, linear part first [N], world frame."""
    pad_force: wp.array2d[wp.vec3]
    """The contact sensor's net force [N] on each pad row (world * pads + pad) from the object, column 0."""
    pad_friction: wp.array2d[wp.vec3]
    """Its tangential part [N] (the difference is the pad's net normal force)."""


@wp.struct
class TaxelGrid:
    """The pads' taxel grids: their size and footprint, the shapes on each pad and the pad model they report through.

    The pad model's fields are :func:`~tacbpm_tasks.sim.tactile.tactile_update_kernel`'s: the grids repeat its
    gain, noise and dropout draws.
    """

    # the grid and the footprint
    rows: int
    """Taxels along the grid's x axis."""
    cols: int
    """Taxels along its y axis."""
    pitch: float
    """Taxel spacing [m]."""
    blur: float
    """Footprint std [m] of a point contact."""
    skin_radius: float
    """Curvature radius [m] of the footprint's Hertz widening (0: none)."""
    pad_body: wp.array[wp.int32]
    """Body of each pad row (world * pads + pad)."""
    frame: wp.array[wp.transform]
    """Each pad row's grid frame in its body's frame (z: outward normal, x: row axis)."""
    # which pad row a contact presses
    shape_body: wp.array[wp.int32]
    """Body of each shape (-1: static)."""
    shape_pad_row: wp.array[wp.int32]
    """Pad row of each shape on a fingertip body, -1 for the others."""
    pads_per_world: int
    """Pads of each world."""
    bodies_per_world: int
    """Bodies of each world."""
    object_body: int
    """The object's template-local body."""
    # the pad model
    gain: wp.array[float]
    """Per-pad sensitivity, per pad row."""
    step: wp.array[wp.int32]
    """Step counter (one element), the pad kernel's noise stream position."""
    force_noise: float
    """The pad's additive force noise std [N] (spread over the taxels)."""
    force_noise_rel: float
    """Multiplicative noise std per taxel reading."""
    dropout: float
    """Probability that a pad reads zero this step (the pad's draw)."""
    seed: int
    """Noise seed (the pad kernel's)."""
    # the sensor model (taxel_sensor_kernel)
    crosstalk: float
    """Share of a reading leaked to each of the four neighbours."""
    rise: float
    """Lag's step weight while a reading's magnitude grows (1: no lag)."""
    fall: float
    """Lag's step weight while it falls (1: no lag)."""
    saturation: float
    """Largest reading [N] of a channel (0: none)."""
    resolution: float
    """Quantization step [N] (0: none)."""
    alive: wp.array2d[float]
    """1 for a working taxel, 0 for a dead one, (pad rows, taxels)."""
    lag: wp.array2d[wp.vec3]
    """The hysteresis state per pad row and taxel [N]."""
    leaked: wp.array2d[wp.vec3]
    """Scratch: each grid after the crosstalk, (pad rows, taxels)."""


@wp.func
def _surface_point(shape_body: wp.array[wp.int32], body_q: wp.array[wp.transform], shape: int, point: wp.vec3):
    """World position of a contact point given in its shape's body frame (the ground has no body).

    Args:
        shape_body: Body of each shape (-1: static).
        body_q: Body poses.
        shape: The contact's shape.
        point: The point [m] in that shape's body frame.
    """
    b = shape_body[shape]
    if b < 0:
        return point
    return wp.transform_point(body_q[b], point)


@wp.kernel(enable_backward=False)
def taxel_clear_kernel(
    # outputs
    taxel_raw: wp.array2d[wp.vec3],
):
    """Zero the accumulator (one thread per pad × taxel).

    Args:
        taxel_raw: The accumulator, (pad rows, taxels).
    """
    i, k = wp.tid()
    taxel_raw[i, k] = wp.vec3(0.0, 0.0, 0.0)


@wp.func
def _pad_of_contact(grid: TaxelGrid, s0: int, s1: int):
    """(pad row, sign of the force on the pad) of a contact between a pad's shape and its world's object, else -1.

    Args:
        grid: The shape-to-pad map and the world layout.
        s0: The contact's first shape.
        s1: Its second shape.
    """
    r0 = grid.shape_pad_row[s0]
    r1 = grid.shape_pad_row[s1]
    if r0 >= 0 and grid.shape_body[s1] == (r0 // grid.pads_per_world) * grid.bodies_per_world + grid.object_body:
        return r0, 1.0
    if r1 >= 0 and grid.shape_body[s0] == (r1 // grid.pads_per_world) * grid.bodies_per_world + grid.object_body:
        return r1, -1.0
    return -1, 1.0


@wp.func
def _spread(
    grid: TaxelGrid, row: int, p_local: wp.vec3, inv_two_var: float, load: wp.vec3, taxel_raw: wp.array2d[wp.vec3]
):
    """Add ``load`` to pad ``row``'s taxels under a Gaussian footprint at ``p_local``, its weights summing to one.

    The footprint's centre is ``p_local`` projected onto the grid, within its extent: a contact beyond the edge is
    felt at the edge.

    Args:
        grid: The grid's size and pitch.
        row: The pad row.
        p_local: The contact point [m] in the pad row's grid frame.
        inv_two_var: 1 / (2 std²) of the footprint [1/m²].
        load: (normal, shear x, shear y) [N] to spread.
        taxel_raw: The accumulator, (pad rows, taxels).
    """
    rows, cols, pitch = grid.rows, grid.cols, grid.pitch
    hx = 0.5 * float(rows - 1) * pitch
    hy = 0.5 * float(cols - 1) * pitch
    cx = wp.clamp(p_local[0], -hx, hx)
    cy = wp.clamp(p_local[1], -hy, hy)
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
    contacts: TaxelContacts,
    grid: TaxelGrid,
    body_q: wp.array[wp.transform],
    # outputs
    taxel_raw: wp.array2d[wp.vec3],
):
    """Spread every pad-object contact's force over its pad's taxels (one thread per contact slot).

    Args:
        contacts: The contacts, the solver's force on each and the contact sensor's sums per pad row.
        grid: The taxel grids, their footprint model and the shape-to-pad map.
        body_q: Body poses of the current state (not in a struct: the states swap at every physics substep).
        taxel_raw: Accumulates (normal, shear x, shear y) [N] per pad row and taxel (row-major), (pad rows, taxels).
    """
    tid = wp.tid()
    if tid >= contacts.count[0]:
        return
    s0 = contacts.shape0[tid]
    s1 = contacts.shape1[tid]
    if s0 < 0 or s1 < 0:
        return
    row, sign = _pad_of_contact(grid, s0, s1)
    if row < 0:
        return
    net_normal = contacts.pad_force[row, 0] - contacts.pad_friction[row, 0]
    if wp.length(net_normal) <= 0.0:
        return  # the pad reads no normal force (and reports no contact)
    f = sign * wp.spatial_top(contacts.force[tid])  # the force on the pad's body
    n = wp.normalize(contacts.normal[tid])
    fn = wp.dot(f, n)
    ft = f - fn * n
    pressure = fn * wp.dot(n, wp.normalize(net_normal))  # the part along the pad's net normal: sums to its length
    p0 = _surface_point(grid.shape_body, body_q, s0, contacts.point0[tid] + contacts.offset0[tid])
    p1 = _surface_point(grid.shape_body, body_q, s1, contacts.point1[tid] + contacts.offset1[tid])
    depth = wp.max(-wp.dot(p1 - p0, n), 0.0)
    X = body_q[grid.pad_body[row]] * grid.frame[row]
    p_local = wp.transform_point(wp.transform_inverse(X), 0.5 * (p0 + p1))
    ft_local = wp.quat_rotate_inv(wp.transform_get_rotation(X), ft)
    inv_two_var = 1.0 / (2.0 * (grid.blur * grid.blur + 0.25 * grid.skin_radius * depth))
    _spread(grid, row, p_local, inv_two_var, wp.vec3(pressure, ft_local[0], ft_local[1]), taxel_raw)


@wp.kernel(enable_backward=False)
def taxel_finish_kernel(
    taxel_raw: wp.array2d[wp.vec3],
    force_out: wp.array[float],
    grid: TaxelGrid,
    # outputs
    taxel_out: wp.array2d[wp.vec3],
):
    """The pad model on each grid: gain, noise, dead-band and dropout (one thread per pad row).

    Runs after :func:`~tacbpm_tasks.sim.tactile.tactile_update_kernel` and before the step counter advances:
    it reads the pad's reported force and repeats the pad's dropout draw.

    Args:
        taxel_raw: Clean (normal, shear x, shear y) [N] per pad row and taxel.
        force_out: The pad's reported force [N] this step (zero: no contact reported).
        grid: The pad model (gain, step counter, noise, dropout and seed).
        taxel_out: Reported (pressure >= 0, shear x, shear y) [N] per pad row and taxel.
    """
    i = wp.tid()
    n_taxel = taxel_raw.shape[1]
    # the pad kernel's draws, in its order: two for the force noise, then the dropout
    rng = wp.rand_init(grid.seed, grid.step[0] * force_out.shape[0] + i)
    if grid.force_noise > 0.0 or grid.force_noise_rel > 0.0:
        wp.randn(rng)
        wp.randn(rng)
    dropped = False
    if grid.dropout > 0.0:
        if wp.randf(rng) < grid.dropout:
            dropped = True
    if dropped or not (force_out[i] > 0.0):
        for k in range(n_taxel):
            taxel_out[i, k] = wp.vec3(0.0, 0.0, 0.0)
        return
    g = grid.gain[i]
    noisy = grid.force_noise > 0.0 or grid.force_noise_rel > 0.0
    add_std = grid.force_noise / wp.sqrt(float(n_taxel))
    trng = wp.rand_init(grid.seed + 7919, grid.step[0] * force_out.shape[0] + i)  # the taxels' own stream
    for k in range(n_taxel):
        v = g * taxel_raw[i, k]
        if noisy:
            for c in range(3):
                v[c] = v[c] + v[c] * grid.force_noise_rel * wp.randn(trng) + add_std * wp.randn(trng)
        v[0] = wp.max(v[0], 0.0)
        if not (wp.isfinite(v[0]) and wp.isfinite(v[1]) and wp.isfinite(v[2])):
            v = wp.vec3(0.0, 0.0, 0.0)
        taxel_out[i, k] = v


@wp.func
def _lagged(x: float, y: float, rise: float, fall: float):
    """One step of the hysteresis lag from ``y`` towards ``x``: weight ``rise`` while |x| > |y|, else ``fall``."""
    a = fall
    if wp.abs(x) > wp.abs(y):
        a = rise
    return y + a * (x - y)


@wp.kernel(enable_backward=False)
def taxel_sensor_kernel(
    force_out: wp.array[float],
    grid: TaxelGrid,
    # outputs
    taxel_out: wp.array2d[wp.vec3],
):
    """The sensor's faults on each reported grid, in place (one thread per pad row; see the module docstring).

    Crosstalk, hysteresis, saturation, quantization, dead taxels and the pad's dead-band, in that order.

    Args:
        force_out: The pad's reported force [N] this step (zero: no contact reported).
        grid: The grid's size and the sensor model (its mask, lag state and scratch).
        taxel_out: The reported grids, (pad rows, taxels): read, then overwritten with what the sensor reports.
    """
    i = wp.tid()
    rows, cols, c = grid.rows, grid.cols, grid.crosstalk
    for k in range(rows * cols):
        r = k // cols
        q = k % cols
        v = taxel_out[i, k]
        kept = float(1.0)
        if c > 0.0:
            if r > 0:
                v = v + c * taxel_out[i, k - cols]
                kept = kept - c
            if r < rows - 1:
                v = v + c * taxel_out[i, k + cols]
                kept = kept - c
            if q > 0:
                v = v + c * taxel_out[i, k - 1]
                kept = kept - c
            if q < cols - 1:
                v = v + c * taxel_out[i, k + 1]
                kept = kept - c
        grid.leaked[i, k] = v - (1.0 - kept) * taxel_out[i, k]
    contact = force_out[i] > 0.0
    for k in range(rows * cols):
        x = grid.leaked[i, k]
        y = grid.lag[i, k]
        y = wp.vec3(
            _lagged(x[0], y[0], grid.rise, grid.fall),
            _lagged(x[1], y[1], grid.rise, grid.fall),
            _lagged(x[2], y[2], grid.rise, grid.fall),
        )
        grid.lag[i, k] = y
        v = y
        if grid.saturation > 0.0:
            s = grid.saturation
            v = wp.vec3(wp.clamp(v[0], 0.0, s), wp.clamp(v[1], -s, s), wp.clamp(v[2], -s, s))
        if grid.resolution > 0.0:
            d = grid.resolution
            v = wp.vec3(wp.round(v[0] / d) * d, wp.round(v[1] / d) * d, wp.round(v[2] / d) * d)
        if not contact:
            v = wp.vec3(0.0, 0.0, 0.0)
        taxel_out[i, k] = grid.alive[i, k] * v
