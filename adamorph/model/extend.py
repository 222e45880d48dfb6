"""Adding a robot to a trained model without retraining it (beyond the paper).

Everything the robots share (human prompt, encoder, decoder, modulation heads) and every other
robot's prompt bank and output head stay frozen; only the new robot's prompt bank P_r and
output head psi are trained. The other robots' outputs therefore do not change at all.
"""

from __future__ import annotations

import copy

from torch import nn

from adamorph.model.network import AdaMorph


def extend_model(base: AdaMorph, new_robots: dict[str, int], replace: bool = False) -> AdaMorph:
    """A copy of ``base`` with fresh prompt banks and heads for ``new_robots`` (name -> DoF);
    with ``replace``, robots ``base`` already has are given fresh ones too."""
    keep = [r for r in base.robot_names if r not in new_robots]
    clash = [r for r in new_robots if r in base.robot_names]
    if clash and not replace:
        raise ValueError(f"the model already has robot(s) {', '.join(clash)}")
    model = AdaMorph(base.cfg, {r: base.robot_dofs[r] for r in keep})
    shared = {k: v for k, v in base.state_dict().items() if not k.startswith(("robot_prompts.", "heads."))}
    model.load_state_dict({**model.state_dict(), **copy.deepcopy(shared)})
    for r in keep:  # robot-specific parameters, re-indexed by name
        source, target = base.robot_names.index(r), model.robot_names.index(r)
        model.robot_prompts[target].data.copy_(base.robot_prompts[source].data)
        model.heads[target].load_state_dict(base.heads[source].state_dict())
    for name, dof in new_robots.items():
        model.add_robot(name, dof)
    return model


def trainable_parameters(model: AdaMorph, robots: list[str]) -> list[nn.Parameter]:
    """Freeze everything but the prompt banks and heads of ``robots``; returns those."""
    for parameter in model.parameters():
        parameter.requires_grad_(False)
    chosen: list[nn.Parameter] = []
    for r in robots:
        k = model.robot_names.index(r)
        chosen.append(model.robot_prompts[k])
        chosen.extend(model.heads[k].parameters())
    for parameter in chosen:
        parameter.requires_grad_(True)
    return chosen
