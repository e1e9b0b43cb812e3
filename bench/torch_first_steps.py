#!/usr/bin/env python3
"""An independent re-computation of nerfcl's first training steps of the seed network, in PyTorch.

    build/nerfcl bench step --preset seed-no-hierarchical --batch-rays 512 --steps 3 --dump DIR
    python3 bench/torch_first_steps.py DIR [--seeds 20]

DIR holds what nerfcl did (bench/step_dump.h): per step its parameters, rays, sample depths, targets,
raw densities, colours, loss and gradients. This script builds the same network from the NeRF paper's
description (8 x 256 ReLU trunk over gamma(x), gamma(x) concatenated again after layer 5, a raw density
head, a 256-wide feature layer, a 128-wide ReLU view layer over [feature, gamma(d)], a sigmoid colour
head; gamma(p) = (p, sin 2^k p, cos 2^k p) for k < L), renders with NeRF's quadrature in float64 and
compares, step by step:
  1. the forward: raw densities, composited colours and the loss against nerfcl's (fp32);
  2. the backward: autograd's gradient of every layer against nerfcl's;
  3. Adam: torch.optim.Adam (the config's lr, betas, eps) from nerfcl's step-0 parameters on the same
     batches, against nerfcl's parameters before each later step;
  4. the start: how many samples have a positive raw density at nerfcl's initialisation, and how often
     PyTorch's own default initialisation of the same network (--seeds of them) starts with none, i.e.
     with every gradient exactly zero (ReLU passes no density gradient, and with all weights w_i = 0 the
     colour gets none either).
Prints one table per check and exits non-zero when a comparison fails its tolerance.
"""
import argparse
import json
import math
import os
import sys

import torch

torch.set_default_dtype(torch.float64)
LAST_DELTA = 1e10  # the seed's delta of the last sample, times |d| (kernels/render/samplers.cl)


def load(folder, step, name):
    with open(os.path.join(folder, f"step{step}_{name}.f32"), "rb") as file:
        return torch.frombuffer(bytearray(file.read()), dtype=torch.float32).to(torch.float64)


def encode(p, levels, include_input):
    """gamma(p) in nerfcl's column order: p, then per k: sin(2^k p) (3 columns), cos(2^k p) (3)."""
    parts = [p] if include_input else []
    for k in range(levels):
        parts += [torch.sin(p * 2.0**k), torch.cos(p * 2.0**k)]
    return torch.cat(parts, dim=-1)


class SeedNetwork(torch.nn.Module):
    """The NeRF MLP written from the paper (with the view branch), layer order as nerfcl's arena."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        w, pos = cfg["width"], 3 * (2 * cfg["position_levels"] + cfg["include_input"])
        dirs = 3 * (2 * cfg["direction_levels"] + cfg["include_input"])
        self.skip = cfg["skip_layer"]
        trunk = []
        for i in range(cfg["depth"]):
            fan_in = pos if i == 0 else (w + pos if i == self.skip + 1 else w)
            trunk.append(torch.nn.Linear(fan_in, w))
        self.trunk = torch.nn.ModuleList(trunk)
        self.sigma = torch.nn.Linear(w, 1)
        self.feature = torch.nn.Linear(w, w)
        self.view = torch.nn.Linear(w + dirs, cfg["view_width"])
        self.rgb = torch.nn.Linear(cfg["view_width"], 3)

    def layers(self):
        return list(self.trunk) + [self.sigma, self.feature, self.view, self.rgb]

    def forward(self, x, d):
        gx = encode(x, self.cfg["position_levels"], self.cfg["include_input"])
        gd = encode(d, self.cfg["direction_levels"], self.cfg["include_input"])
        h = gx
        for i, layer in enumerate(self.trunk):
            if i == self.skip + 1:
                h = torch.cat([gx, h], dim=-1)
            h = torch.relu(layer(h))
        raw = self.sigma(h)[..., 0]
        v = torch.relu(self.view(torch.cat([self.feature(h), gd], dim=-1)))
        return raw, torch.sigmoid(self.rgb(v))

    def load_arena(self, arena, manifest):
        for layer, spec in zip(self.layers(), manifest["layers"]):
            assert (spec["in"], spec["out"]) == (layer.in_features, layer.out_features), spec
            n_w = spec["in"] * spec["out"]
            with torch.no_grad():
                layer.weight.copy_(arena[spec["weight_offset"] : spec["weight_offset"] + n_w].view(spec["out"], spec["in"]))
                layer.bias.copy_(arena[spec["bias_offset"] : spec["bias_offset"] + spec["out"]])

    def arena_of(self, tensors, manifest):
        """Per layer (weight, bias) tensors of the same layout from a flat nerfcl arena."""
        out = []
        for spec in manifest["layers"]:
            n_w = spec["in"] * spec["out"]
            out.append((tensors[spec["weight_offset"] : spec["weight_offset"] + n_w], tensors[spec["bias_offset"] : spec["bias_offset"] + spec["out"]]))
        return out


def render(net, origins, directions, t, background):
    """NeRF eq. 3 with nerfcl's stated quadrature: delta_i = (t_{i+1} - t_i)|d|, the last 1e10 |d|; in
    the dtype of the inputs (float64, or float32 for the tolerance of check 2)."""
    norm = directions.norm(dim=-1, keepdim=True)
    points = origins[:, None, :] + t[..., None] * directions[:, None, :]
    view = (directions / norm)[:, None, :].expand_as(points)
    raw, rgb = net(points, view)
    delta = torch.cat([t[:, 1:] - t[:, :-1], torch.full_like(t[:, :1], LAST_DELTA)], dim=1) * norm
    tau = torch.relu(raw) * delta
    transmittance = torch.exp(-torch.cumsum(torch.cat([torch.zeros_like(tau[:, :1]), tau[:, :-1]], dim=1), dim=1))
    weights = transmittance * (1 - torch.exp(-tau))
    colour = (weights[..., None] * rgb).sum(dim=1) + (1 - weights.sum(dim=1, keepdim=True)) * background
    return raw, colour


def spec_text(err, name, tolerance):
    return f"{name}: {err:.2e} / {tolerance:.2e}" if name else "every gradient exactly 0"


def relative(a, b):
    scale = b.norm().item()
    return (a - b).norm().item() / scale if scale > 0 else (a - b).norm().item()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder")
    parser.add_argument("--seeds", type=int, default=20, help="PyTorch initialisations tried in check 4")
    args = parser.parse_args()
    manifest = json.load(open(os.path.join(args.folder, "manifest.json")))
    cfg, rays, samples = manifest["config"], manifest["rays"], manifest["samples"]
    steps = len(manifest["losses"])
    background = torch.tensor(manifest["background"])
    failures = []

    def batch(step):
        o = load(args.folder, step, "origins").view(rays, 3)
        d = load(args.folder, step, "directions").view(rays, 3)
        t = load(args.folder, step, "t").view(rays, samples)
        target = load(args.folder, step, "target").view(rays, 3)
        return o, d, t, target

    # Checks 1 and 2: forward and gradients at every dumped step, from nerfcl's own parameters.
    # Tolerances: nerfcl runs fp32 GEMMs with k up to 319 through 10 layers, ~1e-6 relative per layer, so
    # 1e-4 on raw densities (relative to their scale) and on the loss. A gradient's fp32 error depends on
    # its conditioning: x = o + t d stored in float32 (~2.4e-7 at |x| ~ 4) becomes ~1e-4 in gamma's 2^9
    # frequency, and the compositor's dL/dtau_i = T_{i+1} g_i - S_i cancels when the alphas are small; a
    # layer's gradient sums 32 768 such terms with mixed signs. So each layer's gradient is held to 4 times
    # the error of the same computation in float32 by PyTorch (measured here, per step and layer: another
    # fp32 implementation's deviation from float64), and at least 1e-4: a wrong formula shows as O(1).
    print("step | loss nerfcl | loss torch | raw sigma rel. err | colour max err | samples with raw > 0 | "
          "worst layer: grad rel. err / tolerance")
    net = SeedNetwork(cfg)
    for step in range(steps):
        net.load_arena(load(args.folder, step, "params"), manifest)
        o, d, t, target = batch(step)
        net32 = SeedNetwork(cfg).float()
        net32.load_arena(load(args.folder, step, "params").float(), manifest)
        _, colour32 = render(net32, o.float(), d.float(), t.float(), background.float())
        ((colour32 - target.float()) ** 2).mean().backward()
        rounded = [torch.cat([l.weight.grad.flatten(), l.bias.grad]).double() for l in net32.layers()]
        net.zero_grad()
        raw, colour = render(net, o, d, t, background)
        loss = ((colour - target) ** 2).mean()
        loss.backward()
        ours_raw = load(args.folder, step, "raw_sigma").view(rays, samples)
        ours_rgb = load(args.folder, step, "rgb").view(rays, 3)
        raw_err = relative(ours_raw, raw.detach())
        rgb_err = (ours_rgb - colour.detach()).abs().max().item()
        grads = net.arena_of(load(args.folder, step, "grads"), manifest)
        worst, worst_name, worst_tolerance, grads_ok = 0.0, "", 0.0, True
        for layer, spec, (gw, gb), g_rounded in zip(net.layers(), manifest["layers"], grads, rounded):
            torch_grad = torch.cat([layer.weight.grad.flatten(), layer.bias.grad])
            ours = torch.cat([gw, gb])
            err = relative(ours, torch_grad) if torch_grad.norm() > 0 else ours.abs().max().item()
            tolerance = max(1e-4, 4 * relative(g_rounded, torch_grad))
            grads_ok = grads_ok and err <= tolerance
            if err / tolerance > (worst / worst_tolerance if worst_tolerance else 0):
                worst, worst_name, worst_tolerance = err, spec["name"], tolerance
        positive = (raw > 0).sum().item()
        print(f"{step} | {manifest['losses'][step]:.6f} | {loss.item():.6f} | {raw_err:.2e} | {rgb_err:.2e} | "
              f"{positive} of {raw.numel()} | {spec_text(worst, worst_name, worst_tolerance)}")
        if not (abs(manifest["losses"][step] - loss.item()) <= 1e-4 * loss.item() and raw_err <= 1e-4
                and rgb_err <= 1e-5 and grads_ok):
            failures.append(f"step {step}")

    # Check 3: torch's Adam from nerfcl's step-0 parameters on the same batches.
    torch_net = SeedNetwork(cfg)
    torch_net.load_arena(load(args.folder, 0, "params"), manifest)
    optimiser = torch.optim.Adam(torch_net.parameters(), lr=cfg["learning_rate"], betas=(0.9, 0.999), eps=cfg["adam_epsilon"])
    decay = lambda s: cfg["lr_decay_rate"] ** (s / cfg["lr_decay_steps"])
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, decay)
    print("\nafter step | parameters rel. err (torch Adam vs nerfcl) | max abs err")
    for step in range(steps - 1):
        o, d, t, target = batch(step)
        optimiser.zero_grad()
        _, colour = render(torch_net, o, d, t, background)
        ((colour - target) ** 2).mean().backward()
        optimiser.step()
        scheduler.step()
        ours = load(args.folder, step + 1, "params")
        theirs = torch.cat([torch.cat([l.weight.detach().flatten(), l.bias.detach()]) for l in torch_net.layers()])
        ordered = torch.cat([torch.cat([w, b]) for w, b in torch_net.arena_of(ours, manifest)])
        err = relative(ordered, theirs)
        print(f"{step} | {err:.2e} | {(ordered - theirs).abs().max().item():.2e}")
        # Adam's first steps move every weight by ~lr whatever its gradient's size, so a sign flip of one
        # tiny gradient moves a weight by 2 lr = 1e-3: compare the whole vector, 1e-4 of its norm.
        if not err <= 1e-4:
            failures.append(f"adam step {step}")

    # Check 4: the start, with nerfcl's initialisation and with PyTorch's own.
    o, d, t, target = batch(0)
    print("\ninitialisation | samples with raw density > 0 at step 0 | gradient norm")
    net.load_arena(load(args.folder, 0, "params"), manifest)
    ours_raw = load(args.folder, 0, "raw_sigma")
    print(f"nerfcl (seed {cfg['seed']}) | {(ours_raw > 0).sum().item()} of {ours_raw.numel()} | "
          f"{load(args.folder, 0, 'grads').norm().item():.3e}")
    dead = 0
    with torch.no_grad():
        for seed in range(args.seeds):
            torch.manual_seed(seed)
            fresh = SeedNetwork(cfg)  # nn.Linear's default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for W and b
            raw, _ = render(fresh, o, d, t, background)
            dead += int((raw > 0).sum().item() == 0)
    print(f"PyTorch default, {args.seeds} seeds | none positive in {dead} of {args.seeds} | "
          f"(those start with every gradient exactly zero)")
    arena = load(args.folder, 0, "params")
    print("\nlayer | fan-in | max |w| sqrt(fan-in) (U(-1, 1) bound: < 1) | var(w) 3 fan-in (uniform: 1)")
    for spec, (w, b) in zip(manifest["layers"], net.arena_of(arena, manifest)):
        print(f"{spec['name']} | {spec['in']} | {w.abs().max().item() * math.sqrt(spec['in']):.4f} | "
              f"{w.var().item() * 3 * spec['in']:.3f}")
    if failures:
        print("\nFAILED: " + ", ".join(failures))
        return 1
    print("\nall comparisons within tolerance")
    return 0


if __name__ == "__main__":
    sys.exit(main())
