"""The VINS losses against values computed by hand."""

import math

import torch

from vins_lerobot.policies.vins import losses


def test_bc_loss_is_mse():
    pi = torch.tensor([[0.5, -0.5], [1.0, 0.0]])
    a = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    assert losses.bc_loss(pi, a).item() == (0.25 + 0.25 + 1.0 + 0.0) / 4


def test_model_loss_is_the_l2_norm_not_its_square():
    pred = torch.tensor([[3.0, 4.0], [0.0, 0.0]])
    target = torch.zeros(2, 2)
    assert losses.model_loss(pred, target).item() == (5.0 + 0.0) / 2
    # Masked-out rows (padded last frames) do not count.
    assert losses.model_loss(pred, target, mask=torch.tensor([True, False])).item() == 5.0


def test_the_value_aware_model_loss_is_the_squared_gap_in_v_and_moves_only_the_prediction():
    v_pred = torch.tensor([-2.0, -1.0], requires_grad=True)
    v_real = torch.tensor([-1.0, -1.0], requires_grad=True)
    loss = losses.value_aware_model_loss(v_pred, v_real)
    assert loss.item() == (1.0 + 0.0) / 2
    loss.backward()
    assert v_pred.grad.tolist() == [-1.0, 0.0] and v_real.grad is None  # V(s') is the target, not trained


def test_td_loss_bootstraps_except_at_terminal_states():
    v_s = torch.tensor([-3.0, -1.0])
    r = torch.tensor([-1.0, 0.0])
    v_next = torch.tensor([-2.0, -7.0])
    terminal = torch.tensor([False, True])
    # targets: -1 + 0.9 * -2 = -2.8 ; 0 (terminal)
    expected = ((-2.8 - -3.0) ** 2 + (0.0 - -1.0) ** 2) / 2
    assert math.isclose(losses.td_loss(v_s, r, v_next, terminal, gamma=0.9).item(), expected, rel_tol=1e-6)


def test_negative_sampling_loss_anchors_on_target_minus_lambda_distance():
    v_tilde = torch.tensor([-10.0, -4.0])
    v_target_s = torch.tensor([-5.0, -2.0])
    dist = torch.tensor([1.0, 0.5])
    # targets: -5 - 5 * 1 = -10 ; -2 - 5 * 0.5 = -4.5
    expected = (0.0 ** 2 + (-4.5 - -4.0) ** 2) / 2
    assert math.isclose(losses.negative_sampling_loss(v_tilde, v_target_s, dist, lam=5.0).item(), expected)


def test_clipped_targets_stay_in_the_range_of_returns():
    v_s, r, terminal = torch.zeros(3), -torch.ones(3), torch.zeros(3, dtype=torch.bool)
    v_next = torch.tensor([-148.0, -10.0, 3.0])  # below any return of gamma 0.98, inside, above 0
    # targets: -1 - 0.98 * 148 -> -50 ; -1 - 9.8 = -10.8 ; -1 + 2.94 = 1.94 -> 0
    expected = (50.0 ** 2 + 10.8 ** 2 + 0.0) / 3
    assert math.isclose(losses.td_loss(v_s, r, v_next, terminal, 0.98, v_min=-50.0).item(), expected, rel_tol=1e-6)
    assert losses.td_loss(v_s, r, v_next, terminal, 0.98).item() > 100 * expected / 50  # unclipped: -146 counts
    # L_ns: the anchor is clipped before lambda * distance is taken off, so a perturbed state stays below it.
    anchor, dist = torch.tensor([-148.0, -2.0]), torch.tensor([1.0, 1.0])
    clipped = losses.negative_sampling_loss(torch.zeros(2), anchor, dist, lam=5.0, v_min=-50.0).item()
    assert math.isclose(clipped, (55.0 ** 2 + 7.0 ** 2) / 2)


def test_return_to_go_sums_the_rest_of_each_episode():
    from vins_lerobot.policies.transitions import return_to_go

    reward = torch.tensor([-1.0, -1.0, 0.0, -1.0, 0.0])
    episode = torch.tensor([0, 0, 0, 1, 1])
    assert return_to_go(reward, episode, 1.0).tolist() == [-2.0, -1.0, 0.0, -1.0, 0.0]
    assert math.isclose(return_to_go(reward, episode, 0.5)[0].item(), -1.0 - 0.5)


def test_value_loss_weights_ns_by_mu_and_drops_it_without_ns():
    l_td, l_ns = torch.tensor(2.0), torch.tensor(3.0)
    assert losses.value_loss(l_td, l_ns, mu=0.5).item() == 3.5
    assert losses.value_loss(l_td, None, mu=0.5).item() == 2.0


def test_targets_carry_no_gradient():
    v_s = torch.tensor([0.0], requires_grad=True)
    v_next = torch.tensor([1.0], requires_grad=True)
    losses.td_loss(v_s, torch.tensor([-1.0]), v_next, torch.tensor([False]), 1.0).backward()
    assert v_next.grad is None and v_s.grad is not None
