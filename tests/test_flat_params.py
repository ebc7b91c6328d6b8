"""The flat parameter buffers (sophy/agent/flat.py) against the same networks kept per tensor."""

from __future__ import annotations

import copy

import torch

from sophy.agent.flat import FlatParams, flatten_adam_state
from sophy.agent.losses import critic_loss, polyak_update
from sophy.agent.networks import QuantileCritics, SquashedGaussianPolicy
from sophy.agent.qr_sac import adam


def critics_pair(dtype=None):
    torch.manual_seed(0)
    plain = QuantileCritics(7, 2, [16, 16], n_quantiles=4, n_critics=2, layer_norm=True)
    flat_net = copy.deepcopy(plain)
    for net in (plain, flat_net):
        net.compute_dtype = dtype
    return plain, flat_net, FlatParams(flat_net, dtype)


def inputs(seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(9, 7, generator=g), torch.rand(9, 2, generator=g) * 2 - 1, torch.randn(9, 4, generator=g)


def test_the_parameters_become_views_of_one_buffer_and_keep_their_values():
    plain, flat_net, flat = critics_pair()
    for a, b in zip(plain.parameters(), flat_net.parameters()):
        assert torch.equal(a, b)
    assert flat.flat.numel() == sum(p.numel() for p in plain.parameters())
    with torch.no_grad():
        flat.flat.add_(1.0)  # a change of the buffer is a change of every parameter
    for a, b in zip(plain.parameters(), flat_net.parameters()):
        torch.testing.assert_close(b, a + 1.0)
    state = flat_net.state_dict()  # the module's state keeps its names and shapes
    assert set(state) == set(plain.state_dict()) and all(state[k].shape == v.shape for k, v in plain.state_dict().items())


def test_gradients_and_adam_steps_match_the_per_tensor_network_in_float32():
    plain, flat_net, flat = critics_pair()
    opt_plain, opt_flat = adam(plain.parameters(), 1e-2), adam([flat.flat], 1e-2)
    for step in range(3):
        obs, act, target = inputs(step)
        opt_plain.zero_grad(set_to_none=True)
        critic_loss(plain(obs, act), target).backward()
        flat.zero_grad()
        critic_loss(flat_net(obs, act), target).backward()
        flat.collect_grads()
        torch.testing.assert_close(flat.grad, torch.cat([p.grad.reshape(-1) for p in plain.parameters()]))
        opt_plain.step()
        opt_flat.step()
        for a, b in zip(plain.parameters(), flat_net.parameters()):
            torch.testing.assert_close(b, a, rtol=1e-6, atol=1e-7)


def test_the_bf16_shadow_gives_the_cast_per_pass_forward_and_its_gradients():
    plain, flat_net, flat = critics_pair(torch.bfloat16)  # plain: each pass casts each parameter
    obs, act, target = inputs()
    q_plain, q_flat = plain(obs, act), flat_net(obs, act)
    assert torch.equal(q_plain, q_flat)  # the same bf16 values either way
    critic_loss(q_plain, target).backward()
    flat.zero_grad()
    critic_loss(q_flat, target).backward()
    flat.collect_grads()
    torch.testing.assert_close(flat.grad, torch.cat([p.grad.reshape(-1) for p in plain.parameters()]))
    # the float32 output layer's gradient arrives too, not only the shadowed layers'
    last = flat_net.weights[-1]
    assert flat.grad[-(last.numel() + flat_net.biases[-1].numel()):].abs().sum() > 0
    # after a change of the weights, the shadow follows only once refreshed
    with torch.no_grad():
        flat.flat.mul_(0.5)
        for p in plain.parameters():
            p.mul_(0.5)
    flat.refresh()
    assert torch.equal(plain(obs, act), flat_net(obs, act))


def test_polyak_on_flat_buffers_is_the_per_tensor_lerp_and_refreshes_the_shadow():
    torch.manual_seed(2)
    online = SquashedGaussianPolicy(5, 2, [8, 8], dropout=0.0)
    target = copy.deepcopy(online)
    with torch.no_grad():
        for p in online.parameters():
            p.add_(torch.randn_like(p))
    expected = [0.9 * t + 0.1 * o for t, o in zip(target.parameters(), online.parameters())]
    target.compute_dtype = torch.bfloat16
    FlatParams(online)
    shadow = FlatParams(target, torch.bfloat16)
    polyak_update(target, online, 0.1)
    for p, e in zip(target.parameters(), expected):
        torch.testing.assert_close(p, e)
    assert torch.equal(shadow.low, shadow.flat.detach().to(torch.bfloat16))


def test_a_per_tensor_adam_state_loads_into_the_flat_optimiser_and_steps_the_same():
    plain, flat_net, flat = critics_pair()
    opt_plain = adam(plain.parameters(), 1e-2)
    for step in range(2):  # moments of two steps, kept per tensor
        obs, act, target = inputs(step)
        opt_plain.zero_grad(set_to_none=True)
        critic_loss(plain(obs, act), target).backward()
        opt_plain.step()
    with torch.no_grad():
        flat.flat.copy_(torch.cat([p.reshape(-1) for p in plain.parameters()]))
    opt_flat = adam([flat.flat], 1e-2)
    opt_flat.load_state_dict(flatten_adam_state(opt_plain.state_dict()))
    obs, act, target = inputs(5)
    opt_plain.zero_grad(set_to_none=True)
    critic_loss(plain(obs, act), target).backward()
    opt_plain.step()
    flat.zero_grad()
    critic_loss(flat_net(obs, act), target).backward()
    flat.collect_grads()
    opt_flat.step()
    for a, b in zip(plain.parameters(), flat_net.parameters()):
        torch.testing.assert_close(b, a, rtol=1e-6, atol=1e-7)

