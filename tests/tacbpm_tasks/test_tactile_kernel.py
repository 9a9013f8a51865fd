"""The tactile kernel against hand-computed cases (synthetic sensor inputs, no physics)."""

import math

import numpy as np
import pytest
import warp as wp

from tacbpm_tasks.sim.tactile import advance_counter_kernel, tactile_update_kernel


class Pads:
    """Two pads: pad 0 on a body yawed 90 degrees and lifted, pad 1 untouched."""

    def __init__(self, *, alpha=0.5, threshold=0.1, **noise):
        self.alpha, self.threshold = alpha, threshold
        self.noise = {"force_noise": 0.0, "force_noise_rel": 0.0, "position_noise": 0.0, "dropout": 0.0} | noise
        s = math.sqrt(0.5)
        self.body_q = wp.array([[0.1, 0.0, 0.3, 0.0, 0.0, s, s], [0, 0, 0, 0, 0, 0, 1.0]], dtype=wp.transform)
        self.pad_body = wp.array([0, 1], dtype=wp.int32)
        # pad frame 1 cm along the body's x axis
        self.pad_offset = wp.array([[0.01, 0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0, 1.0]], dtype=wp.transform)
        self.gain = wp.array([1.0, 1.0], dtype=float)
        self.step_counter = wp.zeros(1, dtype=wp.int32)
        self.force_state = wp.zeros(2, dtype=float)
        self.pos_state = wp.zeros(2, dtype=wp.vec3)
        self.force = wp.zeros(2, dtype=float)
        self.pos = wp.zeros(2, dtype=wp.vec3)

    def update(self, force0, friction0, point0):
        fm = wp.array(np.array([[force0], [[0, 0, 0]]], dtype=np.float32), dtype=wp.vec3)
        fr = wp.array(np.array([[friction0], [[0, 0, 0]]], dtype=np.float32), dtype=wp.vec3)
        pm = wp.array(np.array([[point0], [[0, 0, 0]]], dtype=np.float32), dtype=wp.vec3)
        n = self.noise
        wp.launch(
            tactile_update_kernel,
            dim=2,
            inputs=[
                fm,
                fr,
                pm,
                self.body_q,
                self.pad_body,
                self.pad_offset,
                self.gain,
                self.step_counter,
                self.alpha,
                self.threshold,
                n["force_noise"],
                n["force_noise_rel"],
                n["position_noise"],
                n["dropout"],
                7,
            ],
            outputs=[self.force_state, self.pos_state, self.force, self.pos],
        )
        wp.launch(advance_counter_kernel, dim=1, inputs=[self.step_counter])
        return self.force.numpy(), self.pos.numpy()


def test_pressed_pad_reports_smoothed_normal_force_and_position_in_its_frame():
    pads = Pads(alpha=0.5, threshold=0.1)
    # 2 N normal along world z, plus 0.6 N of friction along x: only the normal part is reported
    world_point = [0.1 + 0.003, 0.01 + 0.002, 0.3 - 0.004]  # pad origin is (0.1, 0.01, 0.3) in the world
    f, p = pads.update([0.6, 0.0, 2.0], [0.6, 0.0, 0.0], world_point)
    assert f[0] == pytest.approx(1.0)  # EMA from zero: 0.5 * 2 N
    # world offset (0.003, 0.002, -0.004) seen from a frame yawed +90 deg: (0.002, -0.003, -0.004)
    assert p[0] == pytest.approx([0.002, -0.003, -0.004], abs=1e-6)
    assert f[1] == 0.0 and np.all(p[1] == 0.0)  # no contact: both channels zero
    f, _ = pads.update([0.6, 0.0, 2.0], [0.6, 0.0, 0.0], world_point)
    assert f[0] == pytest.approx(1.5)


def test_release_goes_to_zero_below_threshold_and_position_is_held_inside():
    pads = Pads(alpha=0.5, threshold=0.3)
    _, p = pads.update([0, 0, 1.0], [0, 0, 0], [0.1 + 0.003, 0.01 + 0.002, 0.3 - 0.004])
    held = [0.002, -0.003, -0.004]  # the contact point in the pad's (yawed) frame: not the cleared value 0
    assert p[0] == pytest.approx(held, abs=1e-6)
    f, p = pads.update([0, 0, 0], [0, 0, 0], [0, 0, 0])  # released: 0.25 N smoothed < 0.3 N threshold
    assert f[0] == 0.0 and np.all(p[0] == 0.0)  # nothing reported ...
    assert pads.force_state.numpy()[0] == pytest.approx(0.25)
    assert pads.pos_state.numpy()[0] == pytest.approx(held, abs=1e-6)  # ... but the last point is held
    _, p = pads.update([0, 0, 2.0], [0, 0, 0], [0.1, 0.01, 0.3])  # a new contact starts where it is
    assert p[0] == pytest.approx([0, 0, 0], abs=1e-6)


def test_below_threshold_contact_reports_nothing():
    pads = Pads(alpha=1.0, threshold=0.5)
    f, p = pads.update([0, 0, 0.2], [0, 0, 0], [0.1, 0.01, 0.3])
    assert f[0] == 0.0 and np.all(p[0] == 0.0)


def test_full_dropout_zeroes_and_noise_changes_readings():
    pads = Pads(alpha=1.0, threshold=0.0, dropout=0.999999)
    f, _ = pads.update([0, 0, 3.0], [0, 0, 0], [0.1, 0.01, 0.3])
    assert f[0] == 0.0
    pads = Pads(alpha=1.0, threshold=0.0, force_noise=0.5)
    readings = [pads.update([0, 0, 3.0], [0, 0, 0], [0.1, 0.01, 0.3])[0][0] for _ in range(50)]
    assert np.std(readings) == pytest.approx(0.5, rel=0.35)
    assert np.mean(readings) == pytest.approx(3.0, abs=0.3)
