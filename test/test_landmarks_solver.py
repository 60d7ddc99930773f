"""The shared pieces of the landmark fits: SO(3) log map (geometry.rotations), Kabsch, block writes, LM loop."""

from __future__ import annotations

import torch

from muc_ros.encoder.landmarks.solver import kabsch_rotation, levenberg_marquardt, set_diagonal_blocks
from muc_ros.geometry.rotations import axis_angle_to_matrix, rotation_log

torch.set_num_threads(1)


def test_rotation_log_inverts_rodrigues_from_zero_to_pi():
    gen = torch.Generator().manual_seed(0)
    axes = torch.nn.functional.normalize(torch.randn(400, 3, generator=gen), dim=-1)
    angles = torch.cat([torch.logspace(-6, -1, 100), torch.linspace(0.1, 3.13, 300)])[:, None]
    truth = (axes * angles).double()
    got = rotation_log(axis_angle_to_matrix(truth))
    assert float((got - truth).abs().max()) < 1e-9
    # an element's result does not depend on the batch it is in (the near-pi path is per element)
    near_pi = axis_angle_to_matrix(truth[-1:])
    small = axis_angle_to_matrix(truth[:1])
    assert torch.equal(rotation_log(small), rotation_log(torch.cat([small, near_pi]))[:1])


def test_kabsch_rotation_is_proper_and_recovers_a_turn():
    gen = torch.Generator().manual_seed(1)
    source = torch.randn(4, 10, 3, generator=gen)
    turn = axis_angle_to_matrix(torch.randn(4, 3, generator=gen))
    target = source @ turn.transpose(1, 2)
    rot, _, _ = kabsch_rotation(target.transpose(1, 2) @ source)
    assert torch.allclose(rot, turn, atol=1e-5)
    mirrored = target * torch.tensor([1.0, 1.0, -1.0])  # no rotation maps it: still a proper rotation
    rot, _, d = kabsch_rotation(mirrored.transpose(1, 2) @ source)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(4), atol=1e-5) and bool((d[:, 2] == -1).all())


def test_set_diagonal_blocks_writes_only_the_diagonal_of_a_view():
    jac = torch.full((2, 8, 7), 5.0)
    blocks = torch.arange(2 * 2 * 9, dtype=torch.float32).reshape(2, 2, 3, 3)
    set_diagonal_blocks(jac[:, 1:7, 1:7], blocks)
    assert torch.equal(jac[:, 1:4, 1:4], blocks[:, 0]) and torch.equal(jac[:, 4:7, 4:7], blocks[:, 1])
    assert bool((jac[:, 1:4, 4:7] == 5.0).all()) and bool((jac[:, 0] == 5.0).all()) and bool((jac[..., 0] == 5.0).all())


def test_levenberg_marquardt_solves_and_skips_the_last_jacobian():
    """A linear least-squares problem is solved; the last candidate is evaluated without its Jacobian."""
    gen = torch.Generator().manual_seed(2)
    a = torch.randn(3, 12, 4, generator=gen)
    b = torch.randn(3, 12, generator=gen)
    asked = []

    def evaluate(state, jacobian):
        asked.append(jacobian)
        return (a @ state[0][..., None])[..., 0] - b, a if jacobian else None, ()

    (x,), _, _ = levenberg_marquardt([torch.zeros(3, 4)], evaluate, lambda s, step: [s[0] + step], 4, 1e-9)
    assert asked == [True, True, True, True, False]
    assert torch.allclose(x, torch.linalg.lstsq(a, b[..., None]).solution[..., 0], atol=1e-4)
