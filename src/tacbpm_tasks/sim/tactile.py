"""Fingertip tactile sensing: a Warp kernel on top of Newton's ``SensorContact``.

``SensorContact`` gives, per world and fingertip, the net contact force from the object and its
force-weighted contact point in the world frame. A real tactile pad reports something different:
a smoothed normal-force magnitude and a contact location in its own frame, both noisy, and nothing
below its noise floor. :func:`tactile_update_kernel` turns the former into the latter and runs inside
the captured simulation graph, so it costs no host round-trip.
"""

from __future__ import annotations

import warp as wp


@wp.kernel(enable_backward=False)
def tactile_update_kernel(
    force_matrix: wp.array2d[wp.vec3],
    friction_matrix: wp.array2d[wp.vec3],
    position_matrix: wp.array2d[wp.vec3],
    body_q: wp.array[wp.transform],
    pad_body: wp.array[wp.int32],
    pad_offset: wp.array[wp.transform],
    gain: wp.array[float],
    step: wp.array[wp.int32],
    alpha: float,
    threshold: float,
    force_noise: float,
    force_noise_rel: float,
    position_noise: float,
    dropout: float,
    seed: int,
    # outputs
    force_state: wp.array[float],
    position_state: wp.array[wp.vec3],
    force_out: wp.array[float],
    position_out: wp.array[wp.vec3],
):
    """One control step of tactile processing for every pad (one thread per world × pad).

    Args:
        force_matrix: Net contact force [N] on each pad's body from the object (column 0), world frame.
        friction_matrix: Its tangential part [N].
        position_matrix: Force-weighted contact point [m], world frame (zero without contact).
        body_q: Body poses of the model.
        pad_body: Body index of each pad.
        pad_offset: Pad frame in its body's frame.
        gain: Per-pad sensitivity (randomized per world).
        step: Step counter (one element), advances the noise stream.
        alpha: EMA weight of the newest reading (1 = no smoothing).
        threshold: Smoothed force [N] below which the pad reports nothing.
        force_noise: Additive force noise std [N].
        force_noise_rel: Multiplicative force noise std (fraction of the reading).
        position_noise: Contact-position noise std [m].
        dropout: Probability that a pad reads zero this step.
        seed: Noise seed.
        force_state: Smoothed force [N] (kept between steps).
        position_state: Smoothed contact position [m] in the pad frame (held after release).
        force_out: Reported force [N]: smoothed force, zero below threshold.
        position_out: Reported contact position [m], pad frame, zero when the force is zero.
    """
    i = wp.tid()
    f = force_matrix[i, 0]
    fn = f - friction_matrix[i, 0]
    clean = wp.length(fn)
    raw = clean * gain[i]
    rng = wp.rand_init(seed, step[0] * force_out.shape[0] + i)
    if force_noise > 0.0 or force_noise_rel > 0.0:
        raw = raw + force_noise * wp.randn(rng) + raw * force_noise_rel * wp.randn(rng)
        raw = wp.max(raw, 0.0)
    if dropout > 0.0:
        if wp.randf(rng) < dropout:
            raw = 0.0
            clean = 0.0
    prev_force = force_state[i]
    fs = alpha * raw + (1.0 - alpha) * prev_force
    force_state[i] = fs
    ps = position_state[i]
    if clean > 0.0:
        X = body_q[pad_body[i]] * pad_offset[i]
        p_local = wp.transform_point(wp.transform_inverse(X), position_matrix[i, 0])
        if position_noise > 0.0:
            p_local = p_local + position_noise * wp.vec3(wp.randn(rng), wp.randn(rng), wp.randn(rng))
        if prev_force >= threshold:
            ps = alpha * p_local + (1.0 - alpha) * ps
        else:
            ps = p_local  # a new contact starts where it is, not where the last one ended
        position_state[i] = ps
    if fs >= threshold:
        force_out[i] = fs
        position_out[i] = ps
    else:
        force_out[i] = 0.0
        position_out[i] = wp.vec3(0.0, 0.0, 0.0)


@wp.kernel(enable_backward=False)
def advance_counter_kernel(counter: wp.array[wp.int32]):
    """Increment a one-element step counter (inside the captured graph).

    Args:
        counter: The counter (one element).
    """
    counter[0] = counter[0] + 1


@wp.kernel(enable_backward=False)
def accumulate_overflow_kernel(step_bits: wp.array[wp.int32], bits: wp.array[wp.int32]):
    """OR one physics step's per-world overflow bitmask into the control step's (inside the captured graph).

    Args:
        step_bits: The physics step's overflow bits per world.
        bits: The control step's, accumulated.
    """
    w = wp.tid()
    bits[w] = bits[w] | step_bits[w]
